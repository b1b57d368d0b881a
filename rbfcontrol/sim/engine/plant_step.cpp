// The plant's RK4 step (rbfcontrol/sim/plant.py) on Pinocchio's own algorithms, and the joint-space dynamics a
// model-based controller reads (rbf_plant_dynamics), compiled against the installed
// Pinocchio's headers by rbfcontrol/native.py and called through ctypes: one call per plant step instead of a dozen
// Python calls (computeFrameJacobian, the wall's reaction, aba, the stage arithmetic, four times each).
//
// The same operations in the same order as Plant.accel and Plant.step (RK4 or semi-implicit Euler, the wall's
// reaction τ − K_e δ (nᵀ J)ᵀ), ABA in Pinocchio's WORLD convention as Plant.accel asks for it:
// tests/test_native_plant.py finds the same states to the last bit.
// A model is rebuilt here from the Python model's joints, placements, inertias, armature, gravity and the tip's
// frame; only revolute joints about their frame's x, y or z (RX, RY, RZ) are supported, the others keep the Python plant.
#include <pinocchio/multibody.hpp>
#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/rnea.hpp>
#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/algorithm/regressor.hpp>
#include "plant_effects.hpp"
#include <cmath>
#include <cstring>
#include <new>
#include <stdexcept>
#include <string>

namespace pin = pinocchio;

namespace {

// Pinocchio's algorithms over a joint collection of the axis-aligned revolute joints (and the mimic joint its
// model code refers to): the same joint models and algorithms as the default collection, whose 25-way variant
// takes three minutes to compile here
template<typename _Scalar, int _Options>
struct JointCollectionRevoluteTpl {
  typedef _Scalar Scalar;
  static constexpr int Options = _Options;
  typedef pin::JointModelRevoluteTpl<Scalar, Options, 0> JointModelRX;
  typedef pin::JointModelRevoluteTpl<Scalar, Options, 1> JointModelRY;
  typedef pin::JointModelRevoluteTpl<Scalar, Options, 2> JointModelRZ;
  typedef pin::JointModelMimicTpl<Scalar, Options, JointCollectionRevoluteTpl> JointModelMimic;
  typedef boost::variant<JointModelRX, JointModelRY, JointModelRZ,
                         boost::recursive_wrapper<JointModelMimic>> JointModelVariant;
  typedef pin::JointDataRevoluteTpl<Scalar, Options, 0> JointDataRX;
  typedef pin::JointDataRevoluteTpl<Scalar, Options, 1> JointDataRY;
  typedef pin::JointDataRevoluteTpl<Scalar, Options, 2> JointDataRZ;
  typedef pin::JointDataMimicTpl<Scalar, Options, JointCollectionRevoluteTpl> JointDataMimic;
  typedef boost::variant<JointDataRX, JointDataRY, JointDataRZ,
                         boost::recursive_wrapper<JointDataMimic>> JointDataVariant;
};
typedef pin::ModelTpl<double, 0, JointCollectionRevoluteTpl> Model;
typedef pin::DataTpl<double, 0, JointCollectionRevoluteTpl> Data;
typedef Model::Frame Frame;

struct Plant {
  Model model;
  Data data;
  pin::FrameIndex fid;
  Eigen::Vector3d normal;
  double wall_pos, wall_k;
  bool has_wall;
  Eigen::VectorXd q, v, tau, tau_wall, tau_friction, qs, v2, v3, v4, a1, a2, a3, a4, qk;
  int friction_model;              // 0 none, 1 coulomb_viscous, 2 sigmoid (rbfcontrol/sim/friction.py)
  Eigen::MatrixXd friction;        // 6 × nv: viscous, coulomb, velocity, φ1, φ2, φ3 per joint
  Data::Matrix6x jac, jac_k;  // a stage's J; the measurement's J at qk (rbf_plant_kinematics)
  Data::Matrix6x jac_dot;     // the tip's J̇ (rbf_plant_dynamics)
  Eigen::Vector3d tip_k;      // the measurement's tip position [m] at qk
  Eigen::VectorXd zero, w;    // the regressor's zero rate and a rate (rbf_plant_regressor, rbf_plant_parameter_matrices)
  Eigen::MatrixXd y;                // n × 10 bodies: Y_SL
  Eigen::MatrixXd body_regressors;  // 6 × 10 bodies: each body's combined regressor (rbf_plant_regressor)
  Model shifted;              // the model with θ + θ_model as its bodies' parameters (rbf_plant_parameter_matrices)
  Data shifted_data;
  Eigen::VectorXd dyn_q, dyn_v;          // the state of the last full rbf_plant_dynamics call, and its D, C, G
  Eigen::MatrixXd dyn_mass, dyn_coriolis;
  Eigen::VectorXd dyn_gravity;
  bool dyn_valid = false;
  bool kinematics_valid;      // whether jac_k and tip_k are those at qk
  Plant() : data(), fid(0), wall_pos(0), wall_k(0), has_wall(false), kinematics_valid(false) {}
};

// Whether q is, bit for bit, the configuration the measurement's J and tip were computed at (the loop measures
// the state it has just stepped to, then steps from it: the first RK4 stage's J is the measurement's)
bool at_measured(const Plant & p, const Eigen::VectorXd & q) {
  return p.kinematics_valid && std::memcmp(q.data(), p.qk.data(), sizeof(double) * q.size()) == 0;
}

// q̈ = ABA(q, v, τ − τ_f(v) − Jᵀ F_e) as Plant.accel does it (computeFrameJacobian in LOCAL_WORLD_ALIGNED first, or the
// measurement's J and tip where q is the measured configuration: the same numbers, not computed again)
void accel(Plant & p, const Eigen::VectorXd & q, const Eigen::VectorXd & v, const Eigen::VectorXd & tau,
           Eigen::VectorXd & out) {
  const Eigen::VectorXd * t = &tau;
  if (p.friction_model != 0) {  // τ − τ_f(q̇), as Friction.torque writes it
    for (Eigen::Index j = 0; j < tau.size(); ++j)
      p.tau_friction[j] = tau[j] - rbf_effects::joint_friction(p.friction_model, p.friction(0, j), p.friction(1, j),
                                                               p.friction(2, j), p.friction(3, j), p.friction(4, j),
                                                               p.friction(5, j), v[j]);
    t = &p.tau_friction;
  }
  if (p.has_wall) {  // eq. 22 reaction: τ − Jᵀ F_e, with F_e = K_e δ n (plant_effects.hpp: C++ calls no kernel)
    const bool reuse = at_measured(p, q);
    if (!reuse) {
      p.jac.setZero();
      pin::computeFrameJacobian(p.model, p.data, q, p.fid, pin::LOCAL_WORLD_ALIGNED, p.jac);
    }
    const Data::Matrix6x & jac = reuse ? p.jac_k : p.jac;
    const Eigen::Vector3d tip = reuse ? p.tip_k : Eigen::Vector3d(p.data.oMf[p.fid].translation());
    const double push = rbf_effects::wall_push(p.normal.data(), p.wall_pos, p.wall_k, tip.data());
    if (push > 0.0) {
      for (Eigen::Index j = 0; j < tau.size(); ++j)
        p.tau_wall[j] = (*t)[j] - push * (p.normal[0] * jac(0, j) + p.normal[1] * jac(1, j)
                                          + p.normal[2] * jac(2, j));
      t = &p.tau_wall;
    }
  }
  // WORLD, the convention Plant.accel passes: 15 % faster than Pinocchio's default LOCAL on the paper's arm (a
  // step's states differ from LOCAL's by rounding)
  out = pin::aba(p.model, p.data, q, v, *t, pin::Convention::WORLD);
}
}  // namespace

extern "C" {

// kinds: 0 RX, 1 RY, 2 RZ (revolute about the joint frame's x, y, z); placements: 12 per joint (R row-major, then t);
// inertias: 10 per joint (mass, lever xyz, I about the COM: xx, xy, yy, xz, yz, zz as Symmetric3 stores it)
void * rbf_plant_new(int n, const int * parents, const int * kinds, const double * placements,
                     const double * inertias, const double * armature, const double * gravity, int ee_parent,
                     const double * ee_placement, const double * normal, double wall_pos, double wall_k,
                     int friction_model, const double * friction) {
  Plant * p = new (std::nothrow) Plant();
  if (!p) return nullptr;
  try {
    auto se3 = [](const double * a) {
      Eigen::Matrix3d r;
      r << a[0], a[1], a[2], a[3], a[4], a[5], a[6], a[7], a[8];
      return pin::SE3(r, Eigen::Vector3d(a[9], a[10], a[11]));
    };
    for (int i = 0; i < n; ++i) {
      const pin::SE3 placement = se3(placements + 12 * i);
      const std::string name = "j" + std::to_string(i + 1);
      pin::JointIndex id;
      typedef JointCollectionRevoluteTpl<double, 0> Joints;
      switch (kinds[i]) {
        case 0: id = p->model.addJoint(parents[i], Joints::JointModelRX(), placement, name); break;
        case 1: id = p->model.addJoint(parents[i], Joints::JointModelRY(), placement, name); break;
        case 2: id = p->model.addJoint(parents[i], Joints::JointModelRZ(), placement, name); break;
        default: throw std::invalid_argument("joint kind");
      }
      const double * y = inertias + 10 * i;
      p->model.inertias[id] = pin::Inertia(y[0], Eigen::Vector3d(y[1], y[2], y[3]),
                                           pin::Symmetric3(y[4], y[5], y[6], y[7], y[8], y[9]));
      p->model.armature[i] = armature[i];
    }
    p->model.gravity = pin::Motion(Eigen::Vector3d(gravity[0], gravity[1], gravity[2]),
                                   Eigen::Vector3d(gravity[3], gravity[4], gravity[5]));
    // append_inertia = false: the frame carries no inertia, and adding its zero inertia to the body would move
    // the body's lever by a rounding (m · (1/m) ≠ 1 for some masses), unlike the Python model's frame
    p->fid = p->model.addFrame(Frame("ee", ee_parent, se3(ee_placement), pin::OP_FRAME), false);
    p->data = Data(p->model);
    p->shifted = p->model;
    p->shifted_data = Data(p->shifted);
    p->normal = Eigen::Vector3d(normal[0], normal[1], normal[2]);
    p->wall_pos = wall_pos;
    p->wall_k = wall_k;
    p->has_wall = wall_k > 0;
    const int nv = p->model.nv;
    for (Eigen::VectorXd * vec : {&p->q, &p->v, &p->tau, &p->tau_wall, &p->tau_friction, &p->qs, &p->v2, &p->v3,
                                  &p->v4, &p->a1, &p->a2, &p->a3, &p->a4, &p->qk, &p->zero, &p->w})
      vec->setZero(nv);
    p->friction_model = friction_model;
    p->friction = Eigen::Map<const Eigen::Matrix<double, 6, Eigen::Dynamic, Eigen::RowMajor>>(friction, 6, nv);
    p->jac.setZero(6, nv);
    p->jac_k.setZero(6, nv);
    p->jac_dot.setZero(6, nv);
    p->tip_k.setZero();
    p->y.setZero(nv, 10 * (p->model.njoints - 1));
    p->body_regressors.setZero(6, 10 * (p->model.njoints - 1));
  } catch (...) {
    delete p;
    return nullptr;
  }
  return p;
}

void rbf_plant_free(void * handle) { delete static_cast<Plant *>(handle); }

// (q, q̇) advanced in place by `substeps` steps of h [s] with τ held: RK4 (integrator 0) or semi-implicit Euler
// (integrator 1), in rbfcontrol.sim.plant.Plant.step's order of operations; returns 0, or 1 on a C++ exception.
int rbf_plant_step(void * handle, double * q, double * dq, const double * tau, double h, int substeps,
                   int integrator) {
  Plant & p = *static_cast<Plant *>(handle);
  const int nv = p.model.nv;
  try {
    p.q = Eigen::Map<const Eigen::VectorXd>(q, nv);
    p.v = Eigen::Map<const Eigen::VectorXd>(dq, nv);
    p.tau = Eigen::Map<const Eigen::VectorXd>(tau, nv);
    const double half = 0.5 * h;  // eq. 22 step: semi-implicit Euler or RK4 on q̈ = ABA(q, q̇, τ − Jᵀ F_e)
    for (int s = 0; s < substeps && integrator == 1; ++s) {  // q̇ += h q̈, then q += h q̇
      accel(p, p.q, p.v, p.tau, p.a1);
      for (int i = 0; i < nv; ++i) {
        p.v[i] = p.v[i] + h * p.a1[i];
        p.q[i] = p.q[i] + h * p.v[i];
      }
    }
    for (int s = 0; s < substeps && integrator == 0; ++s) {
      accel(p, p.q, p.v, p.tau, p.a1);
      for (int i = 0; i < nv; ++i) { p.qs[i] = p.q[i] + half * p.v[i]; p.v2[i] = p.v[i] + half * p.a1[i]; }
      accel(p, p.qs, p.v2, p.tau, p.a2);
      for (int i = 0; i < nv; ++i) { p.qs[i] = p.q[i] + half * p.v2[i]; p.v3[i] = p.v[i] + half * p.a2[i]; }
      accel(p, p.qs, p.v3, p.tau, p.a3);
      for (int i = 0; i < nv; ++i) { p.qs[i] = p.q[i] + h * p.v3[i]; p.v4[i] = p.v[i] + h * p.a3[i]; }
      accel(p, p.qs, p.v4, p.tau, p.a4);
      const double c = h / 6.0;
      for (int i = 0; i < nv; ++i) {
        const double qn = p.q[i] + c * (p.v[i] + 2.0 * p.v2[i] + 2.0 * p.v3[i] + p.v4[i]);
        const double vn = p.v[i] + c * (p.a1[i] + 2.0 * p.a2[i] + 2.0 * p.a3[i] + p.a4[i]);
        p.q[i] = qn;
        p.v[i] = vn;
      }
    }
  } catch (...) {
    return 1;
  }
  Eigen::Map<Eigen::VectorXd>(q, nv) = p.q;
  Eigen::Map<Eigen::VectorXd>(dq, nv) = p.v;
  return 0;
}

// The tip's J (6×n, column-major, LOCAL_WORLD_ALIGNED) and position [m] at q, as pin.computeFrameJacobian gives
// them (the loop's measurement after a step); returns 0, or 1 on a C++ exception.
int rbf_plant_kinematics(void * handle, const double * q, double * jac, double * tip) {
  Plant & p = *static_cast<Plant *>(handle);
  const int nv = p.model.nv;
  try {
    p.kinematics_valid = false;
    p.qk = Eigen::Map<const Eigen::VectorXd>(q, nv);
    p.jac_k.setZero();
    pin::computeFrameJacobian(p.model, p.data, p.qk, p.fid, pin::LOCAL_WORLD_ALIGNED, p.jac_k);
    p.tip_k = p.data.oMf[p.fid].translation();
    p.kinematics_valid = true;
    Eigen::Map<Eigen::MatrixXd> jac_out(jac, 6, nv);
    Eigen::Map<Eigen::Vector3d> tip_out(tip);
    jac_out = p.jac_k;
    tip_out = p.tip_k;
  } catch (...) {
    return 1;
  }
  return 0;
}

// The joint-space dynamics at (q, q̇) as rbfcontrol.model.robot.Robot.operational_space_unchecked takes them from
// Pinocchio's Python API: D (crba, LOCAL convention, its upper triangle mirrored as the binding does), G
// (computeGeneralizedGravity) and, where ``full`` is not 0, C (computeCoriolisMatrix) and the tip's J̇
// (LOCAL_WORLD_ALIGNED, getFrameJacobianTimeVariation on the joints' J and J̇ that computeCoriolisMatrix's forward
// pass leaves in data, as computeJointJacobiansTimeVariation would: the same expressions); the matrices n×n and
// 6×n row by row (as a C-ordered NumPy array holds them), C and J̇ untouched where ``full`` is 0 (a law that needs
// D and G alone: the posture task's null space and gravity); returns 0, or 1 on a C++ exception.
int rbf_plant_dynamics(void * handle, const double * q, const double * dq, int full, double * mass,
                       double * coriolis, double * gravity, double * jac_dot) {
  Plant & p = *static_cast<Plant *>(handle);
  const int nv = p.model.nv;
  try {
    p.q = Eigen::Map<const Eigen::VectorXd>(q, nv);
    p.v = Eigen::Map<const Eigen::VectorXd>(dq, nv);
    pin::crba(p.model, p.data, p.q, pin::Convention::LOCAL);
    p.data.M.triangularView<Eigen::StrictlyLower>() = p.data.M.transpose().triangularView<Eigen::StrictlyLower>();
    typedef Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> RowMajor;
    Eigen::Map<RowMajor>(mass, nv, nv) = p.data.M;
    Eigen::Map<Eigen::VectorXd>(gravity, nv) = pin::computeGeneralizedGravity(p.model, p.data, p.q);
    p.dyn_valid = false;
    if (full != 0) {
      Eigen::Map<RowMajor>(coriolis, nv, nv) = pin::computeCoriolisMatrix(p.model, p.data, p.q, p.v);
      p.dyn_q = p.q;
      p.dyn_v = p.v;
      p.dyn_mass = p.data.M;
      p.dyn_coriolis = p.data.C;
      p.dyn_gravity = Eigen::Map<Eigen::VectorXd>(gravity, nv);
      p.dyn_valid = true;
      p.jac_dot.setZero();
      pin::getFrameJacobianTimeVariation(p.model, p.data, p.fid, pin::LOCAL_WORLD_ALIGNED, p.jac_dot);
      Eigen::Map<RowMajor>(jac_dot, 6, nv) = p.jac_dot;
    }
  } catch (...) {
    return 1;
  }
  return 0;
}
}

extern "C" {
// Slotine and Li's regressor Y_SL (n × 10 bodies, row by row) with Y_SL θ = D(q) q̈_r + C(q, q̇) q̇_r + G(q), C in the
// Christoffel form: the polarisation of rbfcontrol.model.regressor.slotine_li_regressor, Y(q, 0, q̈_r) + (Y(q, q̇ +
// q̇_r, 0) − Y(q, q̇ − q̇_r, 0)) / 4 (its reference: three of Pinocchio's computeJointTorqueRegressor calls), taken
// body by body before the regressor's backward pass, which is linear: each body's regressor B_i = bodyRegressor(v_i,
// a_i) (its force I a + v ×* I v, in its own frame) of the three motions, combined, then carried to every joint that
// supports it once, τ_j = S_jᵀ (⁰X_i* B_i) with S_j joint j's world-frame column. Pinocchio's own backward pass, an
// se3Action of a 6 × 10 block per body and ancestor, is most of a regressor call, so this costs about one of them.
// Returns 0, or 1 on a C++ exception.
int rbf_plant_regressor(void * handle, const double * q, const double * dq, const double * dq_r,
                        const double * ddq_r, double * y) {
  Plant & p = *static_cast<Plant *>(handle);
  const int nv = p.model.nv;
  const int bodies = static_cast<int>(p.model.njoints) - 1;
  try {
    p.q = Eigen::Map<const Eigen::VectorXd>(q, nv);
    const Eigen::Map<const Eigen::VectorXd> v(dq, nv), v_r(dq_r, nv);
    p.w = Eigen::Map<const Eigen::VectorXd>(ddq_r, nv);
    pin::forwardKinematics(p.model, p.data, p.q, p.zero, p.w);  // D q̈_r + G: gravity as the base's acceleration
    for (int i = 1; i <= bodies; ++i)
      p.body_regressors.middleCols<10>(10 * (i - 1)) = pin::bodyRegressor(
          p.data.v[i], p.data.a[i] - p.data.oMi[i].actInv(p.model.gravity));
    for (const double sign : {1.0, -1.0}) {  // (Q(q̇ + q̇_r) − Q(q̇ − q̇_r)) / 4 = C(q, q̇) q̇_r, Q(u) = C(q, u) u
      p.w = v + sign * v_r;
      pin::forwardKinematics(p.model, p.data, p.q, p.w, p.zero);
      for (int i = 1; i <= bodies; ++i)
        p.body_regressors.middleCols<10>(10 * (i - 1)) += (0.25 * sign) * pin::bodyRegressor(p.data.v[i], p.data.a[i]);
    }
    pin::computeJointJacobians(p.model, p.data, p.q);  // the joints' world-frame columns S_j (and oMi, unchanged)
    p.y.setZero(nv, 10 * bodies);
    Eigen::Matrix<double, 6, 10> world;
    for (int i = 1; i <= bodies; ++i) {
      pin::forceSet::se3Action(p.data.oMi[i], p.body_regressors.middleCols<10>(10 * (i - 1)), world);
      for (const pin::JointIndex j : p.model.supports[i]) {
        if (j == 0) continue;
        const int row = p.model.joints[j].idx_v();  // the revolute joints of rbf_plant_new: one column each
        p.y.block<1, 10>(row, 10 * (i - 1)) = p.data.J.col(row).transpose() * world;
      }
    }
    typedef Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> RowMajor;
    Eigen::Map<RowMajor>(y, nv, p.y.cols()) = p.y;
  } catch (...) {
    return 1;
  }
  return 0;
}

// D [kg m²], C (Christoffel form) and G [N m] of the arm whose bodies' parameters are θ (10 × bodies), n×n row by
// row, the D, C, G that rbfcontrol.model.regressor.joint_matrices gets from the regressor (D e_i = Y(q, 0, e_i) θ − G,
// ...: 3n + 1 regressor calls). All three are linear in θ, so here they are those of θ + θ_m less those of θ_m, θ_m the
// model's own parameters: crba, computeCoriolisMatrix and computeGeneralizedGravity twice, whatever θ (θ + θ_m a
// body Pinocchio's Inertia can hold, its mass not 0; where one is 0, the regressor's formula); returns 0, or 1 on a
// C++ exception.
int rbf_plant_parameter_matrices(void * handle, const double * q, const double * dq, const double * theta,
                                 double * mass, double * coriolis, double * gravity) {
  Plant & p = *static_cast<Plant *>(handle);
  const int nv = p.model.nv;
  try {
    p.q = Eigen::Map<const Eigen::VectorXd>(q, nv);
    const Eigen::Map<const Eigen::VectorXd> v(dq, nv), th(theta, p.y.cols());
    Eigen::Map<Eigen::VectorXd> g(gravity, nv);
    typedef Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> RowMajor;
    Eigen::Map<RowMajor> d(mass, nv, nv), c(coriolis, nv, nv);
    bool shifted = true;
    for (pin::JointIndex j = 1; j < (pin::JointIndex)p.model.njoints && shifted; ++j) {
      const Eigen::Matrix<double, 10, 1> pi = p.model.inertias[j].toDynamicParameters() + th.segment<10>(10 * (j - 1));
      shifted = pi[0] != 0.0;
      if (shifted) p.shifted.inertias[j] = pin::Inertia::FromDynamicParameters(pi);
    }
    if (shifted) {  // the model's own D, C, G: those of the last full rbf_plant_dynamics call at this state
      const bool cached = p.dyn_valid && std::memcmp(q, p.dyn_q.data(), sizeof(double) * nv) == 0
                          && std::memcmp(dq, p.dyn_v.data(), sizeof(double) * nv) == 0;
      if (!cached) {
        pin::crba(p.model, p.data, p.q, pin::Convention::LOCAL);
        p.dyn_mass = p.data.M;
        p.dyn_coriolis = pin::computeCoriolisMatrix(p.model, p.data, p.q, v);
        p.dyn_gravity = pin::computeGeneralizedGravity(p.model, p.data, p.q);
      }
      pin::crba(p.shifted, p.shifted_data, p.q, pin::Convention::LOCAL);
      p.shifted_data.M -= p.dyn_mass;  // the upper triangles (crba's), mirrored next
      p.shifted_data.M.triangularView<Eigen::StrictlyLower>() =
          p.shifted_data.M.transpose().triangularView<Eigen::StrictlyLower>();
      d = p.shifted_data.M;
      c = pin::computeCoriolisMatrix(p.shifted, p.shifted_data, p.q, v);
      c -= p.dyn_coriolis;
      g = pin::computeGeneralizedGravity(p.shifted, p.shifted_data, p.q);
      g -= p.dyn_gravity;
      return 0;
    }
    g = pin::computeJointTorqueRegressor(p.model, p.data, p.q, p.zero, p.zero) * th;
    for (int i = 0; i < nv; ++i) {
      p.w.setZero();
      p.w[i] = 1.0;
      d.col(i) = pin::computeJointTorqueRegressor(p.model, p.data, p.q, p.zero, p.w) * th - g;
      p.w = v;
      p.w[i] += 1.0;
      p.tau = pin::computeJointTorqueRegressor(p.model, p.data, p.q, p.w, p.zero) * th;
      p.w = v;
      p.w[i] -= 1.0;
      c.col(i) = 0.25 * (p.tau - pin::computeJointTorqueRegressor(p.model, p.data, p.q, p.w, p.zero) * th);
    }
  } catch (...) {
    return 1;
  }
  return 0;
}
}
