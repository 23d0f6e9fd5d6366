"""The vehicle's camera, from the link's frames to each tab's panel.

  frames.py    a JPEG frame checked whole (size, dimensions), its ROS 2 CompressedImage
               encoding, and the newest-frame stream a link keeps
  overlay.py   the commanded arm and the target drawn over the image, from the camera's pose
  channel.py   the loop process's shared-memory slot for each new frame and its tick
  server.py    the camera's own socket: each tab's iframe takes the frames there by its key
  relay.py     that socket in a process of its own, fed by the loop process's channel
"""
