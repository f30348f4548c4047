%YAML:1.0
# The stand-in's simulated camera (encircle stand-in --cameras with scenarios/paper-camera.json): a distortion-free
# pinhole of 640 x 480 pixels and an 82 degree horizontal field of view, f = 320 / tan(41 deg) = 368.118 px, the
# principal point at the image centre. A real camera's file comes from a calibration (docs/sources.md).
image_width: 640
image_height: 480
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 368.11789, 0., 319.5, 0., 368.11789, 239.5, 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 1
   cols: 5
   dt: d
   data: [ 0., 0., 0., 0., 0. ]
