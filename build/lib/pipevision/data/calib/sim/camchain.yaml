cam0:
  camera_model: pinhole
  intrinsics: [1150.0, 1149.2, 648.4, 479.1]
  distortion_model: radtan
  distortion_coeffs: [-0.085, 0.062, 0.0004, -0.0003]
  resolution: [1292, 964]
  cam_overlaps: [1]
  rostopic: /stereo/left/image_raw
cam1:
  T_cn_cnm1:
  - [0.9999800000933333, -0.0020119812773857046, -0.005995944018823432, -0.2799993699796068]
  - [0.0019879813893854954, 0.9999900000466667, -0.004005962638771252, -0.002562623733079429]
  - [0.006003943981490168, 0.003993962694771148, 0.9999740001213332, -0.00018913124002478964]
  - [0.0, 0.0, 0.0, 1.0]
  camera_model: pinhole
  intrinsics: [1152.3, 1151.6, 641.7, 484.6]
  distortion_model: radtan
  distortion_coeffs: [-0.079, 0.055, -0.0002, 0.0005]
  resolution: [1292, 964]
  cam_overlaps: [0]
  rostopic: /stereo/right/image_raw
