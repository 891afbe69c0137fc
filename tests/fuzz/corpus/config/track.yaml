tracker:
  max_features: 800
  use_imu: off
a:
  b:
    c: 3
