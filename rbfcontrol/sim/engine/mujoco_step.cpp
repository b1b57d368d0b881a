// The MuJoCo plant's step (rbfcontrol/sim/mujoco_plant.py: MujocoPlant.step) in one C call: the package's RK4 on
// MuJoCo's forward dynamics with the joints' friction and eq. (25)'s spring wall at the tip site, the same
// operations in the same order as MujocoPlant.accel (the stages of mj_forward, the wall's force set between the
// position and velocity stages). Compiled against the mujoco wheel's headers and linked to its libmujoco by
// rbfcontrol/native.py, and called through ctypes or, from the compiled period, through its address: its functions
// have the signatures of plant_step.cpp's rbf_plant_step and rbf_plant_kinematics, so the fused period steps either.
// The mjModel and mjData are the Python plant's own (their addresses): the Python objects outlive the handle.
#include <mujoco/mujoco.h>
#include "plant_effects.hpp"
#include <cstring>
#include <new>
#include <vector>

namespace {

struct MjPlant {
  const mjModel * m;
  mjData * d;
  int site, nv;
  double normal[3], wall_pos, wall_k;
  int friction_model;           // 0 none, 1 coulomb_viscous, 2 sigmoid (rbfcontrol/sim/friction.py)
  std::vector<double> friction;  // 6 × nv, row by row: viscous, coulomb, velocity, φ1, φ2, φ3 per joint
  std::vector<double> qs, v2, v3, v4, a1, a2, a3, a4, jacp, jacr, row, solved, applied;
  // MuJoCo's contact as the wall (rbfcontrol/sim/mujoco_contact.py), where contact != 0: the sphere's and the box's
  // geoms, the impedance d, the regulariser R = (1 − d)/d Â, B_e [N s/m]
  int contact, sphere, box;
  double impedance, regulariser, wall_b;
  // the state (q, q̇) whose position and velocity stages d holds from the last full evaluation with the contact
  std::vector<double> staged_q, staged_v;
  bool staged = false;
};

// MuJoCo's profiling timers off while a call of this file runs: the Python bindings install mjcb_time, whose clock
// reads at every stage of mj_forward cost about a third of a contact period (perf on the paper's pd run). They only
// fill mjData.timer; restored on leaving unless another thread has set one since.
class TimersOff {
 public:
  TimersOff() : saved_(mjcb_time) { if (saved_) mjcb_time = nullptr; }
  ~TimersOff() { if (saved_ && !mjcb_time) mjcb_time = saved_; }
  TimersOff(const TimersOff &) = delete;
  TimersOff & operator=(const TimersOff &) = delete;

 private:
  mjfTime saved_;
};

// MuJoCo's kinematics at q and the tip site's translational Jacobian into p.jacp (3 × nv, row-major), its rotational
// one into jacr where given
void site_jacobian(MjPlant & p, const double * q, double * jacr) {
  mju_copy(p.d->qpos, q, p.nv);
  mj_kinematics(p.m, p.d);
  mj_comPos(p.m, p.d);
  mj_jacSite(p.m, p.d, p.jacp.data(), jacr, p.site);
}

// Both geoms' solref from the inverse mass A along the normal at q (MujocoContactPlant._map_stiffness, the same
// calls in the same order): k = d K_e (A + R), b = d B_e (A + R)
void map_stiffness(MjPlant & p, const double * q) {
  const mjModel * m = p.m;
  mjData * d = p.d;
  const int nv = p.nv;
  site_jacobian(p, q, nullptr);
  mj_crb(m, d);
  mj_factorM(m, d);
  for (int j = 0; j < nv; ++j)
    p.row[j] = p.normal[0] * p.jacp[j] + p.normal[1] * p.jacp[nv + j] + p.normal[2] * p.jacp[2 * nv + j];
  mj_solveM(m, d, p.solved.data(), p.row.data(), 1);
  double inverse_mass = 0.0;
  for (int j = 0; j < nv; ++j) inverse_mass += p.row[j] * p.solved[j];
  const double scale = p.impedance * (inverse_mass + p.regulariser);
  mjModel * writable = const_cast<mjModel *>(m);  // the Python plant's own model, which it writes the same way
  for (int geom : {p.sphere, p.box}) {
    writable->geom_solref[2 * geom] = -scale * p.wall_k;
    writable->geom_solref[2 * geom + 1] = -scale * p.wall_b;
  }
}

// τ − τ_f(v) into p.applied
void joint_torque(MjPlant & p, const double * v, const double * tau) {
  const double * f = p.friction.data();
  const int nv = p.nv;
  for (int j = 0; j < nv; ++j)
    p.applied[j] = p.friction_model == 0 ? tau[j] : tau[j] - rbf_effects::joint_friction(
        p.friction_model, f[j], f[nv + j], f[2 * nv + j], f[3 * nv + j], f[4 * nv + j], f[5 * nv + j], v[j]);
}

// Whether d holds the position and velocity stages at (q, v), of the last full evaluation, and nothing has moved its
// state since: then only the stages that depend on the torque are run again. It is the case at each step's first
// stage, whose (q, q̇) is the state rbf_mujoco_contact read F_e at; the stages skipped would compute the same numbers.
bool staged_at(const MjPlant & p, const double * q, const double * v) {
  const std::size_t bytes = sizeof(double) * static_cast<std::size_t>(p.nv);
  return p.staged && !std::memcmp(q, p.staged_q.data(), bytes) && !std::memcmp(v, p.staged_v.data(), bytes) &&
         !std::memcmp(p.d->qpos, q, bytes) && !std::memcmp(p.d->qvel, v, bytes);
}

// mj_forward at (q, v) under p.applied with the solref mapped (MujocoContactPlant.accel and contact_force)
void contact_forward(MjPlant & p, const double * q, const double * v) {
  if (staged_at(p, q, v)) {
    mju_copy(p.d->qfrc_applied, p.applied.data(), p.nv);
    mj_forwardSkip(p.m, p.d, mjSTAGE_VEL, 0);
    return;
  }
  mju_copy(p.d->qvel, v, p.nv);
  map_stiffness(p, q);
  mju_copy(p.d->qfrc_applied, p.applied.data(), p.nv);
  mj_forward(p.m, p.d);
  mju_copy(p.staged_q.data(), q, p.nv);
  mju_copy(p.staged_v.data(), v, p.nv);
  p.staged = true;
}

// q̈ with MuJoCo's contact (MujocoContactPlant.accel)
void contact_accel(MjPlant & p, const double * q, const double * v, const double * tau, double * out) {
  joint_torque(p, v, tau);
  contact_forward(p, q, v);
  mju_copy(out, p.d->qacc, p.nv);
}

// q̈ = MuJoCo's forward dynamics at (q, v) under τ − τ_f(v) − Jᵀ F_e, as MujocoPlant.accel computes it
void accel(MjPlant & p, const double * q, const double * v, const double * tau, double * out) {
  if (p.contact != 0) {
    contact_accel(p, q, v, tau, out);
    return;
  }
  const mjModel * m = p.m;
  mjData * d = p.d;
  const int nv = p.nv;
  mju_copy(d->qpos, q, nv);
  mju_copy(d->qvel, v, nv);
  mj_fwdPosition(m, d);
  joint_torque(p, v, tau);
  double * applied = d->qfrc_applied;
  mju_copy(applied, p.applied.data(), nv);
  if (p.wall_k > 0.0) {
    const double push = rbf_effects::wall_push(p.normal, p.wall_pos, p.wall_k, d->site_xpos + 3 * p.site);
    if (push > 0.0) {
      mj_jacSite(m, d, p.jacp.data(), nullptr, p.site);
      for (int j = 0; j < nv; ++j)
        applied[j] -= push * (p.normal[0] * p.jacp[j] + p.normal[1] * p.jacp[nv + j] + p.normal[2] * p.jacp[2 * nv + j]);
    }
  }
  mj_fwdVelocity(m, d);
  mj_fwdActuation(m, d);
  mj_fwdAcceleration(m, d);
  mj_fwdConstraint(m, d);
  mju_copy(out, d->qacc, nv);
}
}  // namespace

extern "C" {

// model, data: the addresses of the Python plant's mjModel and mjData; site: the tip site's id; friction: 6 × nv
// row by row (Friction.rows)
void * rbf_mujoco_new(void * model, void * data, int site, const double * normal, double wall_pos, double wall_k,
                      int friction_model, const double * friction, int contact, int sphere, int box,
                      double impedance, double regulariser, double wall_b) {
  MjPlant * p = new (std::nothrow) MjPlant();
  if (!p) return nullptr;
  p->m = static_cast<const mjModel *>(model);
  p->d = static_cast<mjData *>(data);
  p->site = site;
  p->nv = p->m->nv;
  for (int i = 0; i < 3; ++i) p->normal[i] = normal[i];
  p->wall_pos = wall_pos;
  p->wall_k = wall_k;
  p->friction_model = friction_model;
  p->friction.assign(friction, friction + 6 * p->nv);
  for (std::vector<double> * vec : {&p->qs, &p->v2, &p->v3, &p->v4, &p->a1, &p->a2, &p->a3, &p->a4})
    vec->assign(p->nv, 0.0);
  p->jacp.assign(3 * p->nv, 0.0);
  p->jacr.assign(3 * p->nv, 0.0);
  p->row.assign(p->nv, 0.0);
  p->solved.assign(p->nv, 0.0);
  p->applied.assign(p->nv, 0.0);
  p->contact = contact;
  p->sphere = sphere;
  p->box = box;
  p->impedance = impedance;
  p->regulariser = regulariser;
  p->wall_b = wall_b;
  p->staged_q.assign(p->nv, 0.0);
  p->staged_v.assign(p->nv, 0.0);
  return p;
}

void rbf_mujoco_free(void * handle) { delete static_cast<MjPlant *>(handle); }

// (q, q̇) advanced in place by `substeps` RK4 steps of h [s] with τ held (integrator 0; another code: status 2),
// as MujocoPlant.step's rk4_step combines the stages; returns 0.
int rbf_mujoco_step(void * handle, double * q, double * dq, const double * tau, double h, int substeps,
                    int integrator) {
  MjPlant & p = *static_cast<MjPlant *>(handle);
  if (integrator != 0) return 2;
  const TimersOff timers;
  const int nv = p.nv;
  const double half = 0.5 * h, c = h / 6.0;
  for (int s = 0; s < substeps; ++s) {
    accel(p, q, dq, tau, p.a1.data());
    for (int i = 0; i < nv; ++i) { p.qs[i] = q[i] + half * dq[i]; p.v2[i] = dq[i] + half * p.a1[i]; }
    accel(p, p.qs.data(), p.v2.data(), tau, p.a2.data());
    for (int i = 0; i < nv; ++i) { p.qs[i] = q[i] + half * p.v2[i]; p.v3[i] = dq[i] + half * p.a2[i]; }
    accel(p, p.qs.data(), p.v3.data(), tau, p.a3.data());
    for (int i = 0; i < nv; ++i) { p.qs[i] = q[i] + h * p.v3[i]; p.v4[i] = dq[i] + h * p.a3[i]; }
    accel(p, p.qs.data(), p.v4.data(), tau, p.a4.data());
    for (int i = 0; i < nv; ++i) {
      const double qn = q[i] + c * (dq[i] + 2.0 * p.v2[i] + 2.0 * p.v3[i] + p.v4[i]);
      const double vn = dq[i] + c * (p.a1[i] + 2.0 * p.a2[i] + 2.0 * p.a3[i] + p.a4[i]);
      q[i] = qn;
      dq[i] = vn;
    }
  }
  return 0;
}

// The tip's J (6×n, column-major: the site's linear then angular rows, world-aligned, as LOCAL_WORLD_ALIGNED) and
// position [m] at q, from MuJoCo's kinematics; returns 0.
int rbf_mujoco_kinematics(void * handle, const double * q, double * jac, double * tip) {
  MjPlant & p = *static_cast<MjPlant *>(handle);
  const TimersOff timers;
  const int nv = p.nv;
  site_jacobian(p, q, p.jacr.data());
  for (int j = 0; j < nv; ++j)
    for (int r = 0; r < 3; ++r) {
      jac[6 * j + r] = p.jacp[r * nv + j];
      jac[6 * j + 3 + r] = p.jacr[r * nv + j];
    }
  for (int r = 0; r < 3; ++r) tip[r] = p.d->site_xpos[3 * p.site + r];
  return 0;
}

// F_e [N] (3, world frame) of MuJoCo's contact at (q, q̇) under the last applied torque: the robot's force on the
// wall, as MujocoContactPlant.contact_force reads it (mj_contactForce, the contact frame turned into the world's);
// returns 0, or 2 without MuJoCo's contact.
int rbf_mujoco_contact(void * handle, const double * q, const double * dq, double * force) {
  MjPlant & p = *static_cast<MjPlant *>(handle);
  if (p.contact == 0) return 2;
  const TimersOff timers;
  mjData * d = p.d;
  contact_forward(p, q, dq);
  double local[6], out[3] = {0.0, 0.0, 0.0};
  for (int i = 0; i < d->ncon; ++i) {
    mj_contactForce(p.m, d, i, local);
    const mjContact & c = d->contact[i];
    const double sign = c.geom[0] == p.sphere ? 1.0 : -1.0;  // geom1's force on geom2, robot on wall
    for (int r = 0; r < 3; ++r)
      out[r] += sign * (c.frame[r] * local[0] + c.frame[3 + r] * local[1] + c.frame[6 + r] * local[2]);
  }
  for (int r = 0; r < 3; ++r) force[r] = out[r];
  return 0;
}
}
