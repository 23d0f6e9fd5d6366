"""Hand-frame sources. Each yields raw frames (JSON text) with a due time."""
