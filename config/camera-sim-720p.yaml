%YAML:1.0
---
# The simulated camera: a Logitech C930e at 1280x720 before calibration (about 82 degrees
# across, f = 730 px), without lens distortion. OpenCV calibration format.
image_width: 1280
image_height: 720
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 730., 0., 640., 0., 730., 360., 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 1
   cols: 5
   dt: d
   data: [ 0., 0., 0., 0., 0. ]
