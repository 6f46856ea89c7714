model ServoMotor
  "DC servo motor armature circuit (Maxon RE 25 118743): L di/dt = u_applied - R i - k_emf w, tau = k_t i"
  // Parameters: docs/design.md, row "motor: Maxon RE 25 118743" (Maxon datasheet).
  // Rotor inertia and viscous friction live in GearTrain: the rotor is cut together with the stiff mesh.
  parameter Real R(unit = "Ohm") = 2.18 "armature (terminal) resistance";
  parameter Real L(unit = "H") = 0.238e-3 "armature (terminal) inductance";
  parameter Real k_t(unit = "N.m/A") = 23.4e-3 "torque constant";
  parameter Real k_emf(unit = "V.s/rad") = 23.4e-3 "back-EMF constant (equals k_t in SI units)";
  parameter Real u_max(unit = "V") = 12 "supply voltage: the command u is clamped to [-u_max, u_max]";
  parameter Real i_start(unit = "A") = 0 "armature current at the start time";
  input Real u(unit = "V") "armature voltage command";
  input Real w(unit = "rad/s") "motor shaft speed";
  output Real tau(unit = "N.m") "motor torque on the rotor";
  output Real i(unit = "A", start = i_start, fixed = true) "armature current";
  Real u_applied(unit = "V") "armature voltage after the supply clamp";
equation
  u_applied = min(max(u, -u_max), u_max);
  L * der(i) = u_applied - R * i - k_emf * w;
  tau = k_t * i;
end ServoMotor;
