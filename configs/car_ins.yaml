# Car IMU + GNSS (../shared/data/car_imu_gps/, mapping configs/inputs/car_imu_gps.yaml):
# planar inertial navigation (planar_ins: px py v h theta b_gy b_gz) driven by the IMU (inputs:
# acc x and y, the three gyro axes), the pitch θ and the gyro biases as states, GNSS positions
# (local X/Y in metres) as measurements. θ carries gravity's share along the forward axis
# (mounting pitch + road grade), followed through outages by the pitch gyro; the yaw rate is
# the gyro's rate about the world's up axis. The process noise is the IMU's own noise, measured on this log (std of
# first differences / √2 at 100 Hz, vibration included): acc x 0.39 m/s², gyr y 0.028, gyr z
# 0.031 rad/s per sample → densities 0.039 m/s²/√Hz, 0.0028 and 0.0031 rad/s/√Hz; the gyro
# biases drift slowly (1e-4 rad/s/√s).
# GNSS std 0.5 m: the value at which the fixes' NIS mean over this log is its χ²(2) mean 2
# (2.00; 0.83 with 1 m): white noise ~0.2–0.3 m (third differences of the fixes) plus slower
# errors.
# Mounting (measured on this log): x forward (acc x follows the GPS speed's rate), y left (acc
# y follows v·ω), z up, pitched nose-up 6.4° (acc x reads +1.1 m/s² = g sin 6.4° on average,
# gyr x sees 0.10·ω in turns, gyr z 0.994·ω); no roll (mean acc y is the mean v·ω).
#   fuse run configs/car_ins.yaml ../shared/data/car_imu_gps -i configs/inputs/car_imu_gps.yaml -o out/
model:
  name: planar_ins
  params: {acc_noise: 0.039, gyro_noise: 0.0031, pitch_gyro_noise: 0.0028,
           gyro_bias_rw: 1.0e-4}
  # lateral_roll: true (the pitch rate less r·sin φ, the roll from acc y; with
  # yaw_rate_var: 0.00096, gyr z's sample noise variance) is not used: on the four outages of
  # benchmarks/bench_car_ins.py it moves the errors both ways (0.8/10.1/5.1/1.3 % instead of
  # 7.1/0.4/1.4/2.7 %) — r·sin φ is the difference of two terms ten times larger, as
  # sensitive to a speed or lateral-accelerometer bias as the effect it corrects
sensors:
  acc: {role: input, components: [x, y]}         # → a_x, a_y (a_y: only with lateral_roll)
  gyr: {role: input, components: [x, y, z]}      # → omega_x, omega_y, omega_z
  gnss:
    model: gnss_position
    std: 0.5
    gate: 0.9999
    params: {dim: 2}
filter:
  type: ekf
  smoother: rts
  # b_gy starts at the mean of gyr y over the first 5 s (0.0030 rad/s; a car's pitch rate
  # averages to ~0 over seconds, as a standing one's does), σ 0.002 (noise of a 5 s mean plus a
  # grade change); from 0 ± 0.01 it needs ~15 s of GNSS to converge (σ 0.0026 rad/s at 216 s),
  # and the outage that starts 9 s into the log ends 164 m off instead of 44 m
  init:
    x0: {b_gy: 0.003}
    std: {px: 2, py: 2, v: 10, theta: 0.2, b_gy: 0.002, b_gz: 0.02}
