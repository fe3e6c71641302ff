%YAML:1.0
---
# The simulated camera at 640x480: the 720p C930e model (f = 730 px at 720 rows) scaled to
# 480 rows (f = 730 * 480 / 720 = 486.667 px), principal point at the image centre, without
# lens distortion. Used by pipeline-bench. OpenCV calibration format.
image_width: 640
image_height: 480
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 486.667, 0., 320., 0., 486.667, 240., 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 1
   cols: 5
   dt: d
   data: [ 0., 0., 0., 0., 0. ]
