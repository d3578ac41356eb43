"""Package data: the arm URDF (ur5_camera.urdf)."""
