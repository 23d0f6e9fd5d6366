"""The 3D scene's looks that cost the browser: lights and materials (console/ui/scene.py)."""

from __future__ import annotations

import json
import struct
from types import SimpleNamespace

import numpy as np
import pytest
import trimesh

from console.robots import load_robot
from console.ui.scene import load_urdf, matte
from tests.consoles import eventually, running_console, tab


def glb_materials(mesh: trimesh.Trimesh) -> list[dict]:
    glb = trimesh.exchange.gltf.export_glb(trimesh.Scene(mesh))
    length = struct.unpack("<I", glb[12:16])[0]
    return json.loads(glb[20:20 + length]).get("materials", [])


def test_a_urdf_colour_reaches_the_browser_as_a_matte_material_of_that_colour():
    urdf = load_urdf(load_robot("hdt_adroit").settings.urdf)
    before = {name: np.array(m.visual.main_color) for name, m in urdf.scene.geometry.items()}
    # As loaded: vertex colours and no material, which three.js makes fully metallic.
    assert all(glb_materials(m) == [] for m in urdf.scene.geometry.values())
    matte(urdf)
    for name, mesh in urdf.scene.geometry.items():
        (material,) = glb_materials(mesh)
        pbr = material["pbrMetallicRoughness"]
        assert pbr["metallicFactor"] < 0.5
        assert np.allclose(np.array(pbr["baseColorFactor"]) * 255, before[name], atol=1.5)


def test_a_mesh_of_several_colours_keeps_them():
    mesh = trimesh.creation.box()
    colours = np.tile([200, 30, 30, 255], (len(mesh.faces), 1))
    colours[::2] = [30, 30, 200, 255]
    mesh.visual = trimesh.visual.ColorVisuals(mesh, face_colors=colours)
    urdf = SimpleNamespace(scene=SimpleNamespace(geometry={"part": mesh}))
    matte(urdf)
    assert isinstance(mesh.visual, trimesh.visual.ColorVisuals)
    assert len(np.unique(mesh.visual.face_colors, axis=0)) == 2


@pytest.mark.socket
def test_the_console_sends_no_shadows_and_no_environment_map(tmp_path):
    with running_console(tmp_path) as app:
        wire = tab(app)
        try:
            eventually(lambda: "EnableLightsMessage" in wire.last
                       and "EnvironmentMapMessage" in wire.last)
            lights = wire.last["EnableLightsMessage"]
            assert lights["enabled"] and not lights["cast_shadow"]
            assert wire.last["EnvironmentMapMessage"]["hdri_data"] is None
        finally:
            wire.close()
