// One slot of the UAV model (SPEC 1.3-1.5) for every env of a CPU batch, fused into one loop.
//
// The reference is uav_torchrl/envs/dynamics.py (``advance`` then ``observe``); this kernel
// computes the same function in float32, element by element, writing each output once, and
// tests/unit/test_slot_kernel.py checks the two against each other. The random numbers are
// drawn by the caller (the env's torch.Generator), so both see the same draws.
#include <torch/extension.h>

#include <ATen/Parallel.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <vector>

namespace {

// Order of the constants vector; uav_torchrl/envs/slot_kernel.py builds it with these names.
enum Const : int {
  kLinkPowerUp, kLinkPowerDc, kUplinkThreshold, kTxScheduled, kTxAlone, kTxPower, kPacketBits,
  kSolarAir, kSolarGround, kEnergyLow, kEnergyResume, kBattery, kArea, kMaxSpeed, kMaxTurn,
  kTwoPi, kHalfSlot, kInvSlot, kSlot, kAoiWeight, kEnergyWeight, kRewardScale, kInvHorizon,
  kInvSpeed, kInvCapacity,
  // physics (uav_torchrl/envs/physics.py)
  kMass, kBodyDrag, kWeightSq, kPerRotor, kProfileThrust, kProfile, kParasite, kInducedThrust,
  kInduced, kRotors, kAltitude, kAltitudeSq, kLosScale, kLosShift, kGainExponent, kRefGain,
  kNlosGain, kInvNoise, kBandwidth,
  kNumConsts
};

inline float propulsion_power(const float* c, float speed, float accel) {
  const float v2 = speed * speed;
  const float drag = accel * c[kMass] + v2 * c[kBodyDrag];
  const float thrust = std::sqrt(c[kWeightSq] + drag * drag) * c[kPerRotor];
  const float profile = (v2 * 3.0f + thrust * c[kProfileThrust]) * std::sqrt(thrust) * c[kProfile];
  const float parasite = v2 * speed * c[kParasite];
  const float inner = std::sqrt(v2 * v2 * 0.25f + thrust * thrust * c[kInducedThrust]);
  const float induced = std::sqrt(inner - v2 * 0.5f) * thrust * c[kInduced];
  return (profile + parasite + induced) * c[kRotors];
}

// SNR of a link at horizontal distance ``dist``, given its LoS and fading uniforms.
inline float link_snr(const float* c, float dist, float u_los, float u_fade, float power) {
  const float p_los = 1.0f / (1.0f + std::exp(-(std::atan(c[kAltitude] / dist) * c[kLosScale] -
                                                c[kLosShift])));
  const bool los = u_los < p_los;
  const float fading = -std::log1p(-u_fade);
  const float dist_sq = c[kAltitudeSq] + dist * dist;
  const float gain = std::exp(std::log(dist_sq) * c[kGainExponent]) *
                     (los ? c[kRefGain] : c[kNlosGain]);
  return gain * fading * power * c[kInvNoise];
}

}  // namespace

// Returns {position, speed, heading, direction, energy, mode, t, sn_has, sn_age, uav_has,
// uav_age, aoi, e_c, restoring, reward, observation, sn_has (bool), uav_has (bool)}.
std::vector<torch::Tensor> slot(
    torch::Tensor consts, torch::Tensor position, torch::Tensor speed, torch::Tensor heading,
    torch::Tensor energy, torch::Tensor mode, torch::Tensor t, torch::Tensor sn_has,
    torch::Tensor sn_age, torch::Tensor uav_has, torch::Tensor uav_age, torch::Tensor aoi,
    torch::Tensor threshold, torch::Tensor solar_prob, torch::Tensor mask, torch::Tensor node_x,
    torch::Tensor node_y, torch::Tensor node_scale, torch::Tensor node_offset, torch::Tensor move,
    torch::Tensor schedule, torch::Tensor offload, torch::Tensor arrivals, torch::Tensor uniforms) {
  TORCH_CHECK(consts.numel() == kNumConsts, "slot kernel: expected ", kNumConsts, " constants");
  for (const auto& x : {position, speed, heading, energy, mode, t, sn_has, sn_age, uav_has,
                        uav_age, aoi, threshold, solar_prob, mask, node_x, node_y, node_scale,
                        node_offset, move, schedule, offload, uniforms}) {
    TORCH_CHECK(x.is_contiguous() && x.device().is_cpu(), "slot kernel: CPU contiguous inputs");
  }
  const int64_t B = sn_has.size(0), N = sn_has.size(1), A = arrivals.stride(0);
  const int64_t D = 7 * N + 8;
  // shapes the loop indexes with (the env guarantees them; a wrong caller gets an error)
  TORCH_CHECK(arrivals.dim() == 2 && arrivals.size(0) == B && arrivals.size(1) >= N &&
                  arrivals.stride(1) == 1 && arrivals.device().is_cpu(),
              "slot kernel: arrivals must be CPU int16 [B, >= N] with unit inner stride");
  TORCH_CHECK(uniforms.size(0) == B && uniforms.size(1) == 5, "slot kernel: uniforms [B, 5]");
  TORCH_CHECK(node_x.size(1) == N + 1 && node_y.size(1) == N + 1 &&
                  node_scale.size(1) == 2 * N + 2 && node_offset.size(1) == 2 * N + 2,
              "slot kernel: node tables of width N + 1 and 2 N + 2");
  TORCH_CHECK(schedule.numel() == B && offload.numel() == B && move.numel() == 2 * B,
              "slot kernel: one action per env");  // their range: the env's _check_discrete
  auto f = sn_has.options();
  auto out_position = torch::empty({B, 2}, f), out_speed = torch::empty({B, 1}, f);
  auto out_heading = torch::empty({B, 1}, f), out_direction = torch::empty({B, 2}, f);
  auto out_energy = torch::empty({B, 1}, f), out_mode = torch::empty({B, 1}, f);
  auto out_t = torch::empty({B, 1}, t.options());
  auto out_sn_has = torch::empty({B, N}, f), out_sn_age = torch::empty({B, N}, f);
  auto out_uav_has = torch::empty({B, N}, f), out_uav_age = torch::empty({B, N}, f);
  auto out_aoi = torch::empty({B, N}, f), out_e_c = torch::empty({B, 1}, f);
  auto out_restoring = torch::empty({B, 1}, f.dtype(torch::kBool));
  auto out_reward = torch::empty({B, 1}, f), out_obs = torch::empty({B, D}, f);
  auto out_sn_bool = torch::empty({B, N}, f.dtype(torch::kBool));
  auto out_uav_bool = torch::empty({B, N}, f.dtype(torch::kBool));

  const float* c = consts.data_ptr<float>();
  const float *pos = position.data_ptr<float>(), *spd = speed.data_ptr<float>();
  const float *hdg = heading.data_ptr<float>(), *egy = energy.data_ptr<float>();
  const float* mde = mode.data_ptr<float>();
  const int64_t* tt = t.data_ptr<int64_t>();
  const float *s_has = sn_has.data_ptr<float>(), *s_age = sn_age.data_ptr<float>();
  const float *u_has = uav_has.data_ptr<float>(), *u_age = uav_age.data_ptr<float>();
  const float* dlt = aoi.data_ptr<float>();
  const int32_t* thr = threshold.data_ptr<int32_t>();
  const float *sp = solar_prob.data_ptr<float>(), *msk = mask.data_ptr<float>();
  const float *nx = node_x.data_ptr<float>(), *ny = node_y.data_ptr<float>();
  const float *nsc = node_scale.data_ptr<float>(), *nof = node_offset.data_ptr<float>();
  const float* mv = move.data_ptr<float>();
  const int64_t *sch = schedule.data_ptr<int64_t>(), *off = offload.data_ptr<int64_t>();
  const int16_t* arr = arrivals.data_ptr<int16_t>();
  const float* un = uniforms.data_ptr<float>();

  float *o_pos = out_position.data_ptr<float>(), *o_spd = out_speed.data_ptr<float>();
  float *o_hdg = out_heading.data_ptr<float>(), *o_dir = out_direction.data_ptr<float>();
  float *o_egy = out_energy.data_ptr<float>(), *o_mde = out_mode.data_ptr<float>();
  int64_t* o_t = out_t.data_ptr<int64_t>();
  float *o_s_has = out_sn_has.data_ptr<float>(), *o_s_age = out_sn_age.data_ptr<float>();
  float *o_u_has = out_uav_has.data_ptr<float>(), *o_u_age = out_uav_age.data_ptr<float>();
  float *o_aoi = out_aoi.data_ptr<float>(), *o_ec = out_e_c.data_ptr<float>();
  bool* o_rst = out_restoring.data_ptr<bool>();
  float *o_rew = out_reward.data_ptr<float>(), *o_obs = out_obs.data_ptr<float>();
  bool *o_sb = out_sn_bool.data_ptr<bool>(), *o_ub = out_uav_bool.data_ptr<bool>();

  at::parallel_for(0, B, 256, [&](int64_t begin, int64_t end) {
    for (int64_t b = begin; b < end; ++b) {
      const int64_t r = b * N;
      const bool working = mde[b] != 0.0f;
      const int64_t s = sch[b];
      const bool scheduled = s != 0;
      const float* u = un + 5 * b;
      float* sh = o_s_has + r; float* sa = o_s_age + r;
      float* uh = o_u_has + r; float* ua = o_u_age + r;
      // 1. arrivals and ageing
      for (int64_t n = 0; n < N; ++n) {
        const float arrive = arr[b * A + n] < thr[r + n] ? 1.0f : 0.0f;
        sa[n] = (s_age[r + n] + s_has[r + n]) * (1.0f - arrive);
        sh[n] = std::max(s_has[r + n], arrive);
        ua[n] = u_age[r + n] + u_has[r + n];
        uh[n] = u_has[r + n];
      }
      // 2. upload of the scheduled SN, its channel at the start-of-slot position (only
      // evaluated when its outcome matters: the draws are the same either way)
      const float x = pos[2 * b], y = pos[2 * b + 1];
      const int64_t k = b * (N + 1);
      const int64_t target = std::max<int64_t>(s - 1, 0);
      const float target_has = sh[target];
      float received = 0.0f;
      if (scheduled && working && target_has != 0.0f) {
        const float dx = nx[k + s] - x, dy = ny[k + s] - y;
        const float snr = link_snr(c, std::sqrt(dx * dx + dy * dy), u[0], u[2], c[kLinkPowerUp]);
        received = snr >= c[kUplinkThreshold] ? target_has : 0.0f;
      }
      ua[target] = received != 0.0f ? sa[target] + 1.0f : ua[target];
      uh[target] = std::max(uh[target], received);
      sh[target] = target_has - received;
      // 3. offload of the whole buffer
      const bool offloading = off[b] != 0 && working;
      const float tx_time = scheduled ? c[kTxScheduled] : c[kTxAlone];
      float held = 0.0f;
      for (int64_t n = 0; n < N; ++n) held += uh[n];
      // the DC link decides only a non-empty offload (an empty one trivially succeeds)
      float delivered = offloading ? 1.0f : 0.0f;
      if (offloading && held != 0.0f) {
        const float dx = nx[k] - x, dy = ny[k] - y;
        const float snr = link_snr(c, std::sqrt(dx * dx + dy * dy), u[1], u[3], c[kLinkPowerDc]);
        const float dc_rate = std::log2(snr + 1.0f) * c[kBandwidth];
        delivered = held * c[kPacketBits] <= dc_rate * tx_time ? 1.0f : 0.0f;
      }
      const float kept = 1.0f - delivered;
      float* da = o_aoi + r;
      float aoi_sum = 0.0f;
      for (int64_t n = 0; n < N; ++n) {
        const float grown = dlt[r + n] + msk[r + n];
        da[n] = grown + (ua[n] - grown) * (uh[n] * delivered);
        aoi_sum += da[n];
        uh[n] *= kept;
        ua[n] *= kept;
      }
      // 4-5. flight, energy and mode
      const float w = working ? 1.0f : 0.0f;
      const float v0 = spd[b];
      const float v1 = std::min(std::max(mv[2 * b], 0.0f), c[kMaxSpeed]) * w;
      const float turn = std::min(std::max(mv[2 * b + 1], -c[kMaxTurn]), c[kMaxTurn]) * w;
      // torch.remainder(phi + turn, 2 pi); |turn| <= pi (config), so one correction is exact
      float phi = hdg[b] + turn;
      if (phi < 0.0f) {
        phi += c[kTwoPi];
      } else if (phi >= c[kTwoPi]) {
        phi -= c[kTwoPi];
      }
      const float cs = std::cos(phi), sn = std::sin(phi);
      const float step = (v0 + v1) * c[kHalfSlot];
      const float px = std::min(std::max(x + step * cs, 0.0f), c[kArea]);
      const float py = std::min(std::max(y + step * sn, 0.0f), c[kArea]);
      const float e_c =
          working ? propulsion_power(c, v0, (v1 - v0) * c[kInvSlot]) * c[kSlot] +
                        (offloading ? tx_time : 0.0f) * c[kTxPower]
                  : 0.0f;
      const float harvest =
          (working ? c[kSolarAir] : c[kSolarGround]) * (u[4] < sp[b] ? 1.0f : 0.0f);
      const float e = std::min(egy[b] + harvest - e_c, c[kBattery]);
      const float m = e >= (working ? c[kEnergyLow] : c[kEnergyResume]) ? 1.0f : 0.0f;
      // 6. outputs
      o_pos[2 * b] = px; o_pos[2 * b + 1] = py;
      o_spd[b] = v1 * m; o_hdg[b] = phi; o_dir[2 * b] = cs; o_dir[2 * b + 1] = sn;
      o_egy[b] = e; o_mde[b] = m; o_t[b] = tt[b] + 1; o_ec[b] = e_c; o_rst[b] = !working;
      o_rew[b] = (aoi_sum * c[kAoiWeight] + e_c * c[kEnergyWeight]) * c[kRewardScale];
      float* ob = o_obs + b * D;
      const float* sc = nsc + 2 * k;
      const float* of = nof + 2 * k;
      for (int64_t j = 0; j <= N; ++j) ob[j] = of[j] + px * sc[j];
      for (int64_t j = N + 1; j < 2 * N + 2; ++j) ob[j] = of[j] + py * sc[j];
      float* q = ob + 2 * N + 2;
      q[0] = v1 * m * c[kInvSpeed]; q[1] = cs; q[2] = sn;
      q += 3;
      const float inv_t = c[kInvHorizon];
      for (int64_t n = 0; n < N; ++n) {
        q[n] = sa[n] * inv_t; q[N + n] = sh[n]; q[2 * N + n] = ua[n] * inv_t;
        q[3 * N + n] = uh[n]; q[4 * N + n] = da[n] * inv_t;
        o_sb[r + n] = sh[n] != 0.0f; o_ub[r + n] = uh[n] != 0.0f;
      }
      q += 5 * N;
      q[0] = e * c[kInvCapacity]; q[1] = m; q[2] = static_cast<float>(tt[b] + 1) * inv_t;
    }
  });
  return {out_position, out_speed, out_heading, out_direction, out_energy, out_mode, out_t,
          out_sn_has, out_sn_age, out_uav_has, out_uav_age, out_aoi, out_e_c, out_restoring,
          out_reward, out_obs, out_sn_bool, out_uav_bool};
}

PYBIND11_MODULE(TORCH_EXTENSION_NAME, m) { m.def("slot", &slot, "One UAV slot (CPU, fused)"); }
