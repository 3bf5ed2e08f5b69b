# The solar-powered UAV data-collection task (SPEC section 2, paper Table I).
# Every key but kernel is a UAVEnvConfig field; tests check these values equal the dataclass defaults.
_target_: uav_torchrl.envs.make_uav_env
_convert_: all
kernel: auto                 # slot implementation: auto (cpp on the CPU, else torch) | torch (any device) | cpp (CPU, fused; built on first use)
n_sensors: 20                # N, sensor nodes in the default task
max_sensors: null            # N_max, padded width (null = n_sensors)
area_size: 200.0             # L, side of the square area (m)
dc_position: [0.0, 160.0]    # C_0, data-center position (m)
sensor_positions: null       # C_1..C_N as [[x, y], ...] (m); null = uniform draws from task_seed
task_seed: 0                 # seed of the default sensor layout
sample_rate: 0.1             # lambda0, Poisson arrival rate per slot (p0 = 1 - exp(-lambda0))
horizon: 100                 # T, slots per episode
slot_duration: 0.5           # tau0 (s)
schedule_duration: 0.25      # tau_s, listening time of a scheduled upload (s)
altitude: 100.0              # H (m)
max_speed: 20.0              # v_max (m/s)
max_turn: 1.0471975511965976 # dphi_max = pi / 3 (rad per slot)
tx_power: 1.0                # P_t, UAV transmit power (W)
sensor_tx_power: 0.05        # P_s, sensor transmit power (W)
bandwidth: 5.0e+6            # B (Hz)
los_a: 11.95                 # beta, LoS model constant
los_b: 0.14                  # beta', LoS model constant
ref_gain_db: -60.0           # beta0, gain at 1 m (dB)
nlos_attenuation: 0.2        # kappa, extra NLoS attenuation (linear)
path_loss_exponent: 2.3      # varsigma
noise_dbm: -100.0            # sigma^2 (dBm)
snr_threshold_db: 2.0        # xi_th (dB)
packet_bits: 10240.0         # w, bits per packet
rotors: 4                    # n_r
blade_drag: 0.012            # chi, blade section drag coefficient
thrust_coef: 0.302           # x_T
solidity: 0.0955             # x_s, rotor solidity
air_density: 1.293           # rho (kg/m^3)
disc_area: 0.0314            # A, rotor disc area (m^2)
fuselage_drag_ratio: 0.834   # d0
induced_power_factor: 0.131  # x_f
fuselage_area: 0.1           # S_FA, fuselage flat-plate area (m^2)
mass: 2.0                    # M (kg)
gravity: 9.8                 # g (m/s^2)
energy_low: 1000.0           # E_th1: below it the UAV lands to restore (J)
energy_resume: 3000.0        # E_th2: at or above it the UAV resumes work (J)
battery_capacity: 6000.0     # E_max (J)
initial_energy: null         # E at reset (J); null = battery_capacity
solar_prob: 0.7              # lambda1, probability of a solar arrival per slot
solar_efficiency: 0.4        # eta1
panel_area: 0.14             # S_u (m^2)
solar_irradiance: 1367.0     # G1 (W/m^2)
atm_max_transmittance: 0.8978 # phi1
atm_extinction: 0.2804       # phi2
scale_height: 8000.0         # h1 (m)
aoi_weight: 1.0              # w1, weight of the summed AoI in the cost
energy_weight: 10.0          # w2, weight of the slot energy in the cost
initial_aoi: 0.0             # delta at reset (slots)
