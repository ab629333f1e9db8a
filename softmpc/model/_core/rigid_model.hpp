// The rigid robot the dynamics pull back, rebuilt joint by joint from the Pinocchio model
// softmpc built in Python (from the generated URDF, or a robot's URDF with the arms'
// chains appended): joint types, axes, placements, inertias and gravity are passed in, so
// the compiled and the NumPy backends evaluate the same robot.
#pragma once

#include <string>
#include <tuple>
#include <vector>

#include <Eigen/Core>

#include "pinocchio/multibody.hpp"

namespace softmpc::core {

// (type name, axis, parent index, placement rotation, placement translation, mass, lever,
// rotational inertia) of one joint, as softmpc.model.backends.compiled.joint_specs gives it.
using JointSpec = std::tuple<std::string, Eigen::Vector3d, int, Eigen::Matrix3d, Eigen::Vector3d,
                             double, Eigen::Vector3d, Eigen::Matrix3d>;

// The one-coordinate joints the core rebuilds (softmpc.model.hybrid.robots.SUPPORTED_JOINTS).
inline pinocchio::JointModel make_joint(const std::string& kind, const Eigen::Vector3d& axis) {
  if (kind == "JointModelRevoluteUnaligned") return pinocchio::JointModelRevoluteUnaligned(axis);
  if (kind == "JointModelPrismaticUnaligned") return pinocchio::JointModelPrismaticUnaligned(axis);
  if (kind == "JointModelRX") return pinocchio::JointModelRX();
  if (kind == "JointModelRY") return pinocchio::JointModelRY();
  if (kind == "JointModelRZ") return pinocchio::JointModelRZ();
  if (kind == "JointModelPX") return pinocchio::JointModelPX();
  if (kind == "JointModelPY") return pinocchio::JointModelPY();
  if (kind == "JointModelPZ") return pinocchio::JointModelPZ();
  throw std::invalid_argument("joint type must be a 1-DOF revolute or prismatic joint, got " +
                              kind);
}

// The Pinocchio model of the joints, in order, under gravity [m/s²].
inline pinocchio::Model rigid_model(const std::vector<JointSpec>& joints,
                                    const Eigen::Vector3d& gravity) {
  pinocchio::Model model;
  for (const auto& [kind, axis, parent, rotation, translation, mass, lever, inertia] : joints) {
    const auto id = model.addJoint(static_cast<pinocchio::JointIndex>(parent),
                                   make_joint(kind, axis), pinocchio::SE3(rotation, translation),
                                   kind + "_" + std::to_string(model.njoints));
    model.appendBodyToJoint(id, pinocchio::Inertia(mass, lever, inertia));
  }
  model.gravity.linear(gravity);
  return model;
}

}  // namespace softmpc::core
