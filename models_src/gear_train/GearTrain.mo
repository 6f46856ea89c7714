model GearTrain
  "Motor rotor, spur gear pair (quasi-static or compliant mesh), self-locking lead screw Tr8x2, blade carriage with end stops"
  // Specification of the GearTrain FMU: model.c implements the same equations (checked by rumoca in
  // tests/test_gear_train.py). Defaults: docs/design.md "Plant parameters".
  // Sign conventions (docs/design.md FMU contract): x, v positive into the cable; f >= 0 compressive,
  // pushing the blade back; mesh_force > 0 when the pinion drives the gear.
  constant Real pi = 3.14159265358979323846;

  // ---- motor rotor: docs/design.md motor row (Maxon RE 25 118743 datasheet) --------------------------
  parameter Real J_motor(unit = "kg.m2") = 1.03e-6 "rotor inertia";
  parameter Real b_motor(unit = "N.m.s/rad") = 2e-7 "rotor viscous friction";
  // ---- spur gear pair: docs/design.md row (ISO 6336-1 typical values; gear-dynamics literature) ------
  parameter Integer mesh_model = 1 "1 = quasi-static (rigid chain + transmission error), 2 = compliant";
  parameter Real ratio(unit = "1") = 10 "gear ratio: motor speed / gear speed";
  parameter Integer z_pinion = 20 "pinion teeth: the mesh stiffness varies at z_pinion phi";
  parameter Real r_base_pinion(unit = "m") = 5e-3 "pinion base radius";
  parameter Real k_mesh(unit = "N/m") = 1e8 "mean mesh stiffness along the line of action";
  parameter Real k_variation(unit = "1") = 0.2 "relative mesh stiffness variation at tooth frequency";
  parameter Real zeta_mesh(unit = "1") = 0.07 "mesh damping ratio on the mesh's equivalent mass";
  parameter Real backlash(unit = "m") = 5e-5 "total backlash along the line of action";
  parameter Real eta_gear(unit = "1") = 0.98 "gear efficiency (load-dependent loss)";
  parameter Real J_gear(unit = "kg.m2") = 2e-5 "output gear + screw inertia";
  parameter Real F_backlash_reg(unit = "N") = 1 "quasi-static mesh: regularisation force of the backlash side switch (chosen)";
  // ---- lead screw Tr8x2: docs/design.md row (eta = tan(lambda)/tan(lambda + phi)) ----------------------
  parameter Real lead(unit = "m") = 2e-3 "lead per revolution";
  parameter Real eta_screw(unit = "1") = 0.35 "screw efficiency (self-locking below 0.5)";
  parameter Real v_reg(unit = "m/s") = 5e-6
    "regularisation speed of the friction signs: self-locking creep v_reg atanh(eta_screw/(1 - eta_screw)) = 3 um/s (chosen)";
  // ---- carriage: docs/design.md row (chosen) ---------------------------------------------------------
  parameter Real m_carriage(unit = "kg") = 0.2 "carriage + blade mass";
  parameter Real c_carriage(unit = "N.s/m") = 20 "carriage viscous friction";
  parameter Real F_coulomb(unit = "N") = 1 "carriage Coulomb friction";
  parameter Real x_min(unit = "m") = 0 "lower end of the travel";
  parameter Real x_max(unit = "m") = 0.01 "upper end of the travel";
  parameter Real k_stop(unit = "N/m") = 1e7
    "end-stop penalty stiffness (chosen: 0.14 mm at the 1390 N stall force; impact at 16.3 mm/s peaks at 1.8 kN, still retractable)";
  parameter Real d_stop(unit = "N.s/m") = 1e4 "end-stop penalty damping (chosen: damping ratio 0.05 on the reflected inertia)";
  parameter Real x_start(unit = "m") = 0 "initial blade position";
  // axial chain along the feed (variables.toml: DIN 103 profile, judgements)
  parameter Real E_screw(unit = "Pa") = 210e9 "steel screw modulus";
  parameter Real screw_root_diameter(unit = "m") = 5.5e-3 "Tr8x2 minor diameter";
  parameter Real screw_free_length(unit = "m") = 0.03 "loaded screw length nut to thrust bearing";
  parameter Real k_nut_axial(unit = "N/m") = 1e8 "nut thread contact";
  parameter Real k_bearing_axial(unit = "N/m") = 2e7 "thrust bearing";
  parameter Real k_frame_axial(unit = "N/m") = 1e7 "frame";
  parameter Real nut_play(unit = "m") = 5e-5 "axial play of the nut";
  parameter Real F_play_reg(unit = "N") = 0.5 "regularisation force of the play side";
  final parameter Real axial_stiffness(unit = "N/m") = 1 / (screw_free_length / (E_screw * pi * screw_root_diameter ^ 2 / 4)
    + 1 / k_nut_axial + 1 / k_bearing_axial + 1 / k_frame_axial) "screw, nut, bearing and frame in series";
  parameter Integer encoder_counts = 2048 "encoder counts per motor revolution (maxon MR Type ML 512 CPT, x4)";
  final parameter Real encoder_resolution(unit = "m") = lead / (encoder_counts * ratio) "blade travel per count";
  parameter Real deflection_start(unit = "m") = 0
    "compliant mesh: initial mesh_deflection (0 = centred in the backlash, backlash/2 = flanks touching; chosen)";

  // ---- calculated parameters ------------------------------------------------------------------
  final parameter Real screw_lever(unit = "m") = lead / (2 * pi) "l = lead/(2 pi), blade travel per screw radian";
  final parameter Real r_base_gear(unit = "m") = ratio * r_base_pinion "gear base radius";
  final parameter Real J_gear_total(unit = "kg.m2") = J_gear + m_carriage * screw_lever ^ 2 "gear-shaft inertia incl. carriage";
  final parameter Real J_eq(unit = "kg.m2") = J_motor + J_gear_total / ratio ^ 2 "rigid-chain inertia at the rotor";
  final parameter Real reflected_inertia(unit = "kg") = J_eq * (ratio / screw_lever) ^ 2 "rigid-chain inertia at the blade (about 1200 kg)";
  final parameter Real m_eq(unit = "kg") = 1 / (r_base_pinion ^ 2 / J_motor + r_base_gear ^ 2 / J_gear_total) "mesh equivalent mass";
  final parameter Real c_mesh(unit = "N.s/m") = 2 * zeta_mesh * sqrt(k_mesh * m_eq) "mesh damping";
  final parameter Real mesh_frequency(unit = "Hz") = sqrt(k_mesh / m_eq) / (2 * pi) "mesh mode (about 19 kHz)";
  final parameter Real w_reg(unit = "rad/s") = v_reg * ratio / screw_lever "rotor speed equivalent of v_reg";

  // ---- interface (docs/design.md FMU contract) ----------------------------------------------------------
  input Real tau(unit = "N.m") "motor torque";
  input Real f(unit = "N") "blade contact force, compressive positive (opposes +x)";
  output Real w(unit = "rad/s", start = 0, fixed = true) "motor shaft speed";
  output Real phi(unit = "rad", start = 0, fixed = true) "motor shaft angle";
  output Real x(unit = "m") "blade position, positive into the cable";
  output Real v(unit = "m/s") "blade speed";
  output Real x_encoder(unit = "m") "blade position as the motor-shaft encoder sees it";

  // ---- internal variables ------------------------------------------------------------------------
  // The compliant mesh uses the relative displacement (small) as its state, not the gear angle:
  // theta_gear = phi/ratio - mesh_deflection/r_base_gear (same system, better conditioned).
  Real mesh_deflection(unit = "m", start = if mesh_model == 2 then deflection_start else 0, fixed = true)
    "compliant: r_base_pinion phi - r_base_gear theta_gear (0 = centred in the backlash); quasi-static: stays 0";
  Real w_gear(unit = "rad/s", start = 0, fixed = true) "gear speed (quasi-static: w/ratio)";
  Real theta_gear(unit = "rad") "gear angle";
  Real alpha "rotor acceleration dw/dt [rad/s2]";
  Real mesh_stiffness(unit = "N/m") "k(phi) = k_mesh (1 + k_variation cos(z_pinion phi))";
  Real mesh_force(unit = "N") "tooth force along the line of action";
  Real transmission_error(unit = "m") "mesh deflection along the line of action incl. backlash";
  Real x_nut(unit = "m") "nut position used by the end stops (quasi-static: rigid chain)";
  Real v_nut(unit = "m/s") "nut speed";
  Real sgn_v "regularised sign of the nut speed";
  Real stop_force(unit = "N") "end-stop force, positive opposing +x";
  Real nut_force(unit = "N") "axial nut force F";
  Real screw_torque(unit = "N.m") "screw torque on the gear shaft";
  Real tau_pinion(unit = "N.m") "quasi-static: screw torque reflected to the pinion";
  Real tau_load(unit = "N.m") "quasi-static: load torque at the pinion incl. the gear loss";
  Real mesh_force_compliant(unit = "N") "compliant: spring-damper tooth force (0 in the backlash gap)";
  Real tau_loss(unit = "N.m") "compliant: gear loss on the rotor";
equation
  // spur gear pair: time-varying mesh stiffness at tooth frequency (docs/design.md spur gear pair)
  mesh_stiffness = k_mesh * (1 + k_variation * cos(z_pinion * phi));

  // nut kinematics: rigid chain (quasi-static) or gear side of the compliant mesh
  x_nut = if mesh_model == 1 then x_start + screw_lever * phi / ratio
          else x_start + screw_lever * (phi / ratio - mesh_deflection / r_base_gear);
  v_nut = if mesh_model == 1 then screw_lever * w / ratio else screw_lever * w_gear;
  sgn_v = tanh(v_nut / v_reg);

  // carriage (docs/design.md carriage row): penalty end stops beyond the travel, viscous and Coulomb friction
  stop_force = if x_nut > x_max then k_stop * (x_nut - x_max) + d_stop * v_nut
               else if x_nut < x_min then k_stop * (x_nut - x_min) + d_stop * v_nut
               else 0;
  nut_force = f + c_carriage * v_nut + F_coulomb * sgn_v + stop_force;

  // lead screw Tr8x2 (docs/design.md row): l F + l (1/eta - 1) |F| sgn(v)
  screw_torque = screw_lever * nut_force + screw_lever * (1 / eta_screw - 1) * abs(nut_force) * sgn_v;

  // quasi-static mesh: rigid chain on J_eq, gear loss (1/eta_gear - 1)|tau_pinion| sgn(w)
  tau_pinion = screw_torque / ratio;
  tau_load = tau_pinion + (1 / eta_gear - 1) * abs(tau_pinion) * tanh(w / w_reg);

  // compliant mesh: spring-damper while in contact, 0 in the backlash gap; gear loss on the rotor side
  mesh_force_compliant = if mesh_deflection > backlash / 2 then
                           mesh_stiffness * (mesh_deflection - backlash / 2) + c_mesh * (r_base_pinion * w - r_base_gear * w_gear)
                         else if mesh_deflection < -backlash / 2 then
                           mesh_stiffness * (mesh_deflection + backlash / 2) + c_mesh * (r_base_pinion * w - r_base_gear * w_gear)
                         else 0;
  tau_loss = (1 / eta_gear - 1) * abs(r_base_pinion * mesh_force_compliant) * tanh(w / w_reg);

  // dynamics
  der(phi) = w;
  alpha = if mesh_model == 1 then (tau - b_motor * w - tau_load) / J_eq
          else (tau - b_motor * w - r_base_pinion * mesh_force_compliant - tau_loss) / J_motor;
  der(w) = alpha;
  der(mesh_deflection) = if mesh_model == 1 then 0 else r_base_pinion * w - r_base_gear * w_gear;
  der(w_gear) = if mesh_model == 1 then alpha / ratio
                else (r_base_gear * mesh_force_compliant - screw_torque) / J_gear_total;

  // mesh force and transmission error; quasi-static: load-side torque incl. the gear inertia over
  // r_base_gear, deflection F/k(phi) plus the backlash side (backlash/2) tanh(F/F_backlash_reg)
  mesh_force = if mesh_model == 1 then (screw_torque + J_gear_total * alpha / ratio) / r_base_gear
               else mesh_force_compliant;
  transmission_error = if mesh_model == 1 then
                         mesh_force / mesh_stiffness + backlash / 2 * tanh(mesh_force / F_backlash_reg)
                       else mesh_deflection;

  // blade (outputs)
  theta_gear = phi / ratio - transmission_error / r_base_gear;
  // the blade behind the gear side: the nut's play side and the axial deflection under the nut force
  x = (if mesh_model == 1 then x_start + screw_lever * theta_gear else x_nut)
      - (nut_play / 2 * tanh(nut_force / F_play_reg) + nut_force / axial_stiffness);
  v = v_nut;
  // the encoder counts whole steps of the motor angle; blind to transmission error and backlash
  x_encoder = x_start + screw_lever * floor(phi / (2 * pi / encoder_counts)) * (2 * pi / encoder_counts) / ratio;
end GearTrain;
