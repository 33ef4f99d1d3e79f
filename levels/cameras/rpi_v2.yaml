%YAML:1.0
---
camera_name: rpi_v2
image_width: 640
image_height: 480
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 530.3, 0., 319.5, 0., 530.3, 239.5, 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 1
   cols: 5
   dt: d
   data: [ 0.12, -0.25, 0., 0., 0. ]
mount_forward: 0.05
mount_height: 0.117
mount_pitch_down_deg: 30.0
