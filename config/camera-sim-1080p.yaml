%YAML:1.0
---
# The simulated camera at 1920x1080: the 720p C930e model (f = 730 px at 720 rows) scaled to
# 1080 rows (f = 730 * 1080 / 720 = 1095 px), principal point at the image centre, without
# lens distortion. Used by pipeline-bench. OpenCV calibration format.
image_width: 1920
image_height: 1080
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 1095., 0., 960., 0., 1095., 540., 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 1
   cols: 5
   dt: d
   data: [ 0., 0., 0., 0., 0. ]
