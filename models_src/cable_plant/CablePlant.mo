model CablePlant
  "Insulated ACSR 150/20 conductor under the rotary stripper's blade: an eccentric XLPE ring over round outer strands, a straight wedge edge rotating around it; per angle the elastic-plastic dent and the fracture cut of the insulation over the engaged chord, the crowns of the outer strands dented plastically, cable bending in series, the axial pull that strips the cut insulation"
  // The specification of the CablePlant FMU; model.c implements the same equations for ../framework
  // (README.md, "Equations"). Parameter defaults and their sources: variables.toml.
  constant Real pi = 3.14159265358979323846;
  constant Real golden_angle = 2.39996322972865332 "pi*(3 - sqrt(5)) [rad]: phase increment of the unevenness";
  // --- geometry (row "conductor ACSR 150/20 (paper Table 1)")
  parameter Real insulation_thickness(unit = "m") = 3.3e-3;
  parameter Real gap(unit = "m") = 1e-3 "blade start to insulation surface: the surface is at x = gap";
  parameter Real conductor_diameter(unit = "m") = 16.6e-3 "the crowns' circle";
  parameter Real steel_core_diameter(unit = "m") = 5.56e-3;
  parameter Real steel_strand_diameter(unit = "m") = 1.85e-3;
  parameter Real aluminium_strand_diameter(unit = "m") = 2.78e-3;
  parameter Real eccentricity(unit = "m") = 0 "conductor centre's offset from the stripper's axis";
  parameter Real eccentricity_angle(unit = "rad") = 0 "toward which the conductor is offset";
  parameter Integer outer_strand_count = 15;
  parameter Real lay_angle(unit = "rad") = 0.2561163833520941 "atan(pi / 12): lay ratio 12";
  parameter Real strand_phase(unit = "rad") = 0 "the first outer crown's angle about the conductor's centre";
  // --- bending (row "cable bending (paper Eq. 9)")
  parameter Real E_steel(unit = "Pa") = 200e9;
  parameter Real E_aluminium(unit = "Pa") = 62e9;
  parameter Real E_insulation(unit = "Pa") = 0.25e9;
  parameter Real span(unit = "m") = 10e-3 "free span clamp to blade (0 = rigid)";
  // --- the materials
  parameter Real nu_insulation(unit = "1") = 0.46;
  parameter Real insulation_yield_stress(unit = "Pa") = 10e6;
  parameter Real insulation_fracture_energy(unit = "J/m2") = 1500;
  parameter Real insulation_tensile_strength(unit = "Pa") = 20e6;
  parameter Real nu_aluminium(unit = "1") = 0.33;
  parameter Real aluminium_yield_stress(unit = "Pa") = 160e6;
  parameter Real flank_friction(unit = "1") = 0.3 "mu of the insulation on the wedge's flanks";
  // --- the blade
  parameter Real blade_edge_length(unit = "m") = 30e-3;
  parameter Real blade_tip_radius(unit = "m") = 10e-6;
  parameter Real blade_wedge_angle(unit = "rad") = 0.5235987755982988 "2 beta (30 deg)";
  parameter Real edge_tilt(unit = "rad") = 0 "the edge out of the cross-section plane";
  parameter Real stiffness_scale(unit = "1") = 1;
  // --- unevenness (chosen)
  parameter Real unevenness_amplitude(unit = "1") = 0.05;
  parameter Real unevenness_wavelength(unit = "m") = 0.8e-3;
  parameter Integer seed = 1;
  // --- the cut, the rotation, the strip
  parameter Boolean cutting = true;
  parameter Real rotation_speed(unit = "rev/s") = 0;
  parameter Real pitch(unit = "m/rev") = 0 "0: a ring cut; > 0: a helix meeting fresh material each pass";
  parameter Real residue_tolerance(unit = "m") = 5e-5;
  parameter Integer ring_bins = 180;
  parameter Real strip_force(unit = "N") = 100;
  parameter Real strip_speed(unit = "m/s") = 0.025;
  parameter Real strip_length(unit = "m") = 0.1;
  parameter Boolean stripping = false "the stripper pulls (a tunable the scenario switches)";
  parameter Real solver_step(unit = "s") = 1e-4 "sampling period of the history (the FMU's substep)";
  // --- bending stiffness, Eq. 9: EI = sum E_i I_i about the cable axis (rings: n (I_own + A r^2 / 2))
  final parameter Real A_st = pi * steel_strand_diameter ^ 2 / 4;
  final parameter Real I_st = pi * steel_strand_diameter ^ 4 / 64;
  final parameter Real A_al = pi * aluminium_strand_diameter ^ 2 / 4;
  final parameter Real I_al = pi * aluminium_strand_diameter ^ 4 / 64;
  final parameter Real r_al1 = steel_core_diameter / 2 + aluminium_strand_diameter / 2;
  final parameter Real r_al2 = r_al1 + aluminium_strand_diameter;
  final parameter Real I_steel = 7 * I_st + 6 * A_st * steel_strand_diameter ^ 2 / 2;
  final parameter Real I_aluminium = 24 * I_al + A_al * (9 * r_al1 ^ 2 + 15 * r_al2 ^ 2) / 2;
  final parameter Real I_insulation = pi / 64 * ((conductor_diameter + 2 * insulation_thickness) ^ 4 - conductor_diameter ^ 4);
  parameter Real EI(unit = "N.m2") = E_steel * I_steel + E_aluminium * I_aluminium + E_insulation * I_insulation;
  parameter Real compliance_bend = span ^ 3 / (3 * EI) "cantilever compliance [m/N]";
  final parameter Boolean rigid = span <= 0 "no bending: the edge's depth is explicit (no algebraic loop)" annotation(Evaluate = true);
  parameter Real k_bend(unit = "N/m") = if span > 0 then 3 * EI / span ^ 3 else 1e30;
  // --- the contact's constants
  final parameter Real tan_beta = tan(blade_wedge_angle / 2);
  final parameter Real outer_radius = conductor_diameter / 2 + insulation_thickness;
  final parameter Real rc = conductor_diameter / 2;
  final parameter Real r_s = aluminium_strand_diameter / 2;
  final parameter Real bin_width = 2 * pi / ring_bins;
  final parameter Real tan_half_bin = tan(bin_width / 2);
  final parameter Real strand_pitch_angle = 2 * pi / outer_strand_count;
  final parameter Real crown_curvature = r_s / cos(lay_angle - edge_tilt) ^ 2;
  parameter Real tip_width(unit = "m") = 2 * blade_tip_radius * cos(blade_wedge_angle / 2);
  parameter Real insulation_flow_pressure(unit = "Pa") = (2 + pi) * insulation_yield_stress / sqrt(3);
  parameter Real conductor_flow_pressure(unit = "Pa") = (2 + pi) * aluminium_yield_stress / sqrt(3);
  final parameter Real p_cut = insulation_fracture_energy / (2 * insulation_flow_pressure * tan_beta)
    "dent at which the wedge's flow force reaches the cut: beyond it only the cut runs";
  parameter Real cut_force_per_length(unit = "N/m") = insulation_fracture_energy + insulation_flow_pressure * tip_width
    + 2 * flank_friction * insulation_flow_pressure * p_cut;
  parameter Real cutting_resistance(unit = "N") = cut_force_per_length * min(2 * sqrt(2 * outer_radius * insulation_thickness
    - insulation_thickness ^ 2) / cos(edge_tilt), blade_edge_length);
  parameter Real k_insulation(unit = "N/m") = 0.01 / LayerCompliance(insulation_thickness, tip_width, E_insulation, nu_insulation);
  parameter Real k_conductor(unit = "N/m") = 1 / CrownCompliance(CrownArea(10e-6, crown_curvature, blade_tip_radius,
    blade_wedge_angle / 2, tip_width), tip_width, E_aluminium, nu_aluminium);
  final parameter Real bin_angle[ring_bins] = {(i - 0.5) * bin_width for i in 1:ring_bins};
  final parameter Real bin_thickness[ring_bins] = {outer_radius - eccentricity * cos(bin_angle[i] - eccentricity_angle)
    - sqrt(rc ^ 2 - eccentricity ^ 2 * sin(bin_angle[i] - eccentricity_angle) ^ 2) for i in 1:ring_bins}
    "local thickness to the crowns' circle";
  final parameter Real bin_crown_angle[ring_bins] = {bin_angle[i] - eccentricity / rc * sin(bin_angle[i] - eccentricity_angle)
    - strand_phase for i in 1:ring_bins} "the bin's angle about the conductor's centre, first order in e / Rc";
  // --- inputs and outputs
  input Real x(unit = "m") "blade position (positive into the cable)";
  input Real v(unit = "m/s") "blade speed (the contact is rate-independent)";
  output Real f(unit = "N") "contact force (compressive positive)";
  output Real depth(unit = "m");
  output Real cut_depth(unit = "m") "at the blade's angle";
  output Real plastic_depth(unit = "m") "at the blade's angle";
  output Real conductor_damage(unit = "m") "the worst strand's dent";
  output Integer layer "0 nothing, 1 insulation, 2 a crown";
  output Real residue(unit = "m") "at the blade's angle";
  output Real residue_max(unit = "m");
  output Real residue_mean(unit = "m");
  output Real cut_through_fraction(unit = "1");
  output Real engaged_length(unit = "m");
  output Real strand_force(unit = "N");
  output Real stripped_length(unit = "m", start = 0, fixed = true);
  output Real blade_angle(unit = "rad", start = 0, fixed = true);
  output Integer strip_state(start = 0, fixed = true) "0 not pulled, 1 coming off, 2 stripped, 3 failed";
  output Real strip_force_required(unit = "N", start = 0, fixed = true);
  output Real bending_deflection(unit = "m");
  Real unevenness(unit = "1") "material multiplier 1 + a n(x - gap)";
  Real kappa(unit = "1");
  // the committed history, sampled at the end of every substep
  discrete Real bin_cut[ring_bins](each start = 0, each fixed = true);
  discrete Real bin_dent[ring_bins](each start = 0, each fixed = true);
  discrete Real bin_turn[ring_bins](each start = 0, each fixed = true) "the pass a helix's bin holds";
  discrete Real bin_worst_residue[ring_bins](each start = -1, each fixed = true) "-1: no completed pass";
  discrete Real strand_dent[outer_strand_count](each start = 0, each fixed = true);
  // the edge
  Real delta(unit = "m") "depth of the edge's middle below the surface, net of bending";
  Real re(unit = "m") "the edge line's distance from the stripper's axis";
  Real tan_clip "the edge's lateral half-extent over re: the chord or the blade";
  Real crown_offset(unit = "rad") "the crowns' rotation with the axial position";
  // per bin: a helix's new pass meets fresh material; then the edge over the bin and its law
  Real pass[ring_bins];
  Real cut_held[ring_bins];
  Real dent_held[ring_bins];
  Real cos_d[ring_bins];
  Real tan_d[ring_bins];
  Real tan_lo[ring_bins];
  Real tan_hi[ring_bins];
  Real s_mid[ring_bins];
  Real radius[ring_bins];
  Real approach[ring_bins];
  Real edge_length[ring_bins];
  Real valley[ring_bins];
  Real room[ring_bins];
  Real width[ring_bins];
  Real residue_metal[ring_bins];
  Real compliance[ring_bins] "per unit length [m2/N]";
  Real trial[ring_bins] "per unit length [N/m]";
  Real limit_dent[ring_bins];
  Real limit_cut[ring_bins];
  Real cut_yields[ring_bins] "1 or 0";
  Real limit[ring_bins];
  Real hardening[ring_bins];
  Real loaded[ring_bins] "1 or 0";
  Real yielding[ring_bins] "1 or 0";
  Real excess[ring_bins];
  Real taken[ring_bins];
  Real bin_force[ring_bins] "[N]";
  Real cut_pending[ring_bins];
  Real dent_pending[ring_bins];
  Real own_residue[ring_bins] "over the crowns' circle, committed";
  Real ring_residue[ring_bins] "a ring: the committed residue; a helix: the worst of the completed passes (uncut before one)";
  // per outer strand: its crown under the edge
  Real crown_x[outer_strand_count];
  Real crown_y[outer_strand_count];
  Real crown_normal[outer_strand_count];
  Real crown_lateral[outer_strand_count];
  Real crown_q[outer_strand_count] "penetration into the undeformed crown";
  Real crown_touched[outer_strand_count] "1 or 0";
  Real crown_yielding[outer_strand_count] "1 or 0";
  Real dent_pending_strand[outer_strand_count];
  Real crown_force[outer_strand_count];
  Real engaged_part[ring_bins];
  Real through_part[ring_bins];
  Real ligament_part[ring_bins];
  Real turn_next[ring_bins];
  Real worst_next[ring_bins];
  Real ligament_area(unit = "m2");
equation
  unevenness = 1 + unevenness_amplitude * (sin(2 * pi * (x - gap) / unevenness_wavelength + seed * golden_angle)
    + sin(2 * pi * (x - gap) / (unevenness_wavelength / 1.618033988749895) + seed * 2 * golden_angle)
    + sin(2 * pi * (x - gap) / (unevenness_wavelength / 2.618033988749895) + seed * 3 * golden_angle)) / 3;
  kappa = stiffness_scale * unevenness;
  der(blade_angle) = 2 * pi * rotation_speed;
  der(stripped_length) = if strip_state == 1 then strip_speed else 0;
  crown_offset = if pitch > 0 then pitch * blade_angle / (2 * pi) * tan(lay_angle) / (rc - r_s) else 0;
  // the edge in series with the cable's bending (an algebraic loop: Newton in model.c)
  delta = if rigid then x - gap else x - gap - compliance_bend * f;
  re = outer_radius - delta;
  tan_clip = noEvent(if delta > 0 then min(sqrt(max(outer_radius ^ 2 - re ^ 2, 0)), blade_edge_length * cos(edge_tilt) / 2) / re else 0);
  for i in 1:ring_bins loop
    pass[i] = noEvent(floor((blade_angle - bin_angle[i]) / (2 * pi) + 0.5));
    cut_held[i] = noEvent(if pitch > 0 and pass[i] > pre(bin_turn[i]) then 0 else pre(bin_cut[i]));
    dent_held[i] = noEvent(if pitch > 0 and pass[i] > pre(bin_turn[i]) then 0 else pre(bin_dent[i]));
    cos_d[i] = cos(bin_angle[i] - blade_angle);
    tan_d[i] = noEvent(if cos_d[i] > 0 then sin(bin_angle[i] - blade_angle) / cos_d[i] else 0);
    tan_lo[i] = max((tan_d[i] - tan_half_bin) / (1 + tan_d[i] * tan_half_bin), -tan_clip);
    tan_hi[i] = min((tan_d[i] + tan_half_bin) / (1 - tan_d[i] * tan_half_bin), tan_clip);
    s_mid[i] = 0.5 * re * (tan_lo[i] + tan_hi[i]);
    radius[i] = sqrt(re ^ 2 + s_mid[i] ^ 2);
    approach[i] = outer_radius - radius[i] - cut_held[i] - dent_held[i];
    edge_length[i] = re * (tan_hi[i] - tan_lo[i]) / cos(edge_tilt);
    valley[i] = min((rc * (bin_crown_angle[i] - crown_offset - strand_pitch_angle
      * noEvent(floor((bin_crown_angle[i] - crown_offset) / strand_pitch_angle + 0.5)))) ^ 2 / (2 * crown_curvature), r_s);
    room[i] = bin_thickness[i] + valley[i] - cut_held[i] - dent_held[i];
    width[i] = tip_width + 2 * dent_held[i] * tan_beta;
    residue_metal[i] = max(room[i], 0);
    compliance[i] = LayerCompliance(residue_metal[i], width[i], E_insulation, nu_insulation) / kappa
      + LayerCompliance(aluminium_strand_diameter, width[i] + residue_metal[i], E_aluminium, nu_aluminium);
    trial[i] = noEvent(if compliance[i] > 0 then approach[i] / compliance[i] else 0);
    limit_dent[i] = if not cutting or dent_held[i] < p_cut * (1 - 1e-12)
      then kappa * insulation_flow_pressure * (tip_width + 2 * dent_held[i] * (tan_beta + flank_friction)) else 1e300;
    limit_cut[i] = if cutting then kappa * (insulation_fracture_energy + insulation_flow_pressure * tip_width
      + 2 * flank_friction * insulation_flow_pressure * dent_held[i]) else 1e300;
    cut_yields[i] = noEvent(if limit_cut[i] <= limit_dent[i] then 1 else 0);
    limit[i] = if cut_yields[i] > 0.5 then limit_cut[i] else limit_dent[i];
    hardening[i] = if cut_yields[i] > 0.5 then 0 else 2 * kappa * insulation_flow_pressure * (tan_beta + flank_friction);
    loaded[i] = noEvent(if cos_d[i] > 0 and tan_hi[i] > tan_lo[i] and approach[i] > 0 and room[i] > 1e-12 then 1 else 0);
    yielding[i] = noEvent(if loaded[i] > 0.5 and trial[i] >= limit[i] * (1 - 1e-9) then 1 else 0);
    excess[i] = noEvent(if yielding[i] > 0.5 then max(trial[i] - limit[i], 0) * compliance[i] else 0);
    taken[i] = noEvent(if yielding[i] < 0.5 then 0 elseif cut_yields[i] > 0.5 then min(excess[i], room[i])
      else min(excess[i] / (1 + hardening[i] * compliance[i]), if cutting then min(p_cut - dent_held[i], room[i]) else room[i]));
    cut_pending[i] = cut_held[i] + (if cut_yields[i] > 0.5 then taken[i] else 0);
    dent_pending[i] = dent_held[i] + (if cut_yields[i] > 0.5 then 0 else taken[i]);
    bin_force[i] = noEvent(if loaded[i] < 0.5 then 0 elseif yielding[i] > 0.5 then edge_length[i] * min(trial[i], limit[i]
      + hardening[i] * taken[i]) else edge_length[i] * trial[i]);
    own_residue[i] = noEvent(if bin_thickness[i] - pre(bin_cut[i]) - pre(bin_dent[i]) > 1e-12
      then bin_thickness[i] - pre(bin_cut[i]) - pre(bin_dent[i]) else 0);
    engaged_part[i] = loaded[i] * edge_length[i];
    through_part[i] = noEvent(if ring_residue[i] <= residue_tolerance then 1 else 0);
    ligament_part[i] = ring_residue[i] * (rc + 0.5 * ring_residue[i]) * bin_width;
    turn_next[i] = noEvent(if pitch > 0 and pass[i] > pre(bin_turn[i]) then pass[i] else pre(bin_turn[i]));
    worst_next[i] = noEvent(if pitch > 0 and pass[i] > pre(bin_turn[i]) then max(pre(bin_worst_residue[i]), own_residue[i])
      else pre(bin_worst_residue[i]));
    ring_residue[i] = if pitch > 0 then (if pre(bin_worst_residue[i]) >= 0 then pre(bin_worst_residue[i]) else bin_thickness[i])
      else own_residue[i];
  end for;
  for k in 1:outer_strand_count loop
    crown_x[k] = eccentricity * cos(eccentricity_angle) + (rc - r_s) * cos(strand_phase + crown_offset + strand_pitch_angle * (k - 1));
    crown_y[k] = eccentricity * sin(eccentricity_angle) + (rc - r_s) * sin(strand_phase + crown_offset + strand_pitch_angle * (k - 1));
    crown_normal[k] = crown_x[k] * cos(blade_angle) + crown_y[k] * sin(blade_angle);
    crown_lateral[k] = crown_y[k] * cos(blade_angle) - crown_x[k] * sin(blade_angle);
    crown_q[k] = crown_normal[k] + r_s - re;
    crown_touched[k] = noEvent(if delta > 0 and crown_q[k] - pre(strand_dent[k]) > 0 and abs(crown_lateral[k]) <= tan_clip * re
      and crown_normal[k] > 0 then 1 else 0);
    crown_yielding[k] = noEvent(if crown_touched[k] > 0.5 and (crown_q[k] - pre(strand_dent[k])) / CrownCompliance(CrownArea(pre(strand_dent[k]),
      crown_curvature, blade_tip_radius, blade_wedge_angle / 2, tip_width), tip_width, E_aluminium, nu_aluminium)
      >= conductor_flow_pressure * CrownArea(pre(strand_dent[k]), crown_curvature, blade_tip_radius, blade_wedge_angle / 2, tip_width) * (1 - 1e-9) then 1 else 0);
    dent_pending_strand[k] = noEvent(if crown_yielding[k] > 0.5 then CrownYieldDent(crown_q[k], pre(strand_dent[k]), crown_curvature,
      blade_tip_radius, blade_wedge_angle / 2, tip_width, E_aluminium, nu_aluminium, conductor_flow_pressure) else pre(strand_dent[k]));
    crown_force[k] = noEvent(if crown_touched[k] < 0.5 then 0 elseif crown_yielding[k] > 0.5 then conductor_flow_pressure
      * CrownArea(dent_pending_strand[k], crown_curvature, blade_tip_radius, blade_wedge_angle / 2, tip_width)
      else (crown_q[k] - pre(strand_dent[k])) / CrownCompliance(CrownArea(pre(strand_dent[k]), crown_curvature, blade_tip_radius,
      blade_wedge_angle / 2, tip_width), tip_width, E_aluminium, nu_aluminium));
  end for;
  strand_force = sum(crown_force);
  f = sum(bin_force) + strand_force;
  engaged_length = sum(engaged_part);
  conductor_damage = max(dent_pending_strand);
  layer = if strand_force > 0 then 2 elseif f > 0 then 1 else 0;
  bending_deflection = compliance_bend * f;
  depth = max(x - gap - bending_deflection, 0);
  // the bin under the edge's middle
  cut_depth = cut_pending[BinAt(blade_angle, bin_width, ring_bins)];
  plastic_depth = dent_pending[BinAt(blade_angle, bin_width, ring_bins)];
  residue = noEvent(if bin_thickness[BinAt(blade_angle, bin_width, ring_bins)] - cut_depth - plastic_depth > 1e-12
    then bin_thickness[BinAt(blade_angle, bin_width, ring_bins)] - cut_depth - plastic_depth else 0);
  residue_max = max(ring_residue);
  residue_mean = sum(ring_residue) / ring_bins;
  cut_through_fraction = sum(through_part) / ring_bins;
  ligament_area = sum(ligament_part);
  when sample(solver_step, solver_step) then
    bin_turn = turn_next;
    bin_worst_residue = worst_next;
    bin_cut = cut_pending;
    bin_dent = dent_pending;
    strand_dent = dent_pending_strand;
    strip_force_required = if pre(strip_state) == 0 and stripping then insulation_tensile_strength * ligament_area
      else pre(strip_force_required);
    strip_state = if pre(strip_state) == 0 and stripping then (if insulation_tensile_strength * ligament_area <= strip_force then 1 else 3)
      elseif pre(strip_state) == 1 and stripped_length >= strip_length then 2 else pre(strip_state);
  end when;
end CablePlant;

function LayerCompliance
  "Elastic compliance per unit length [m2/N] of a layer of thickness h bonded to a rigid base under a flat contact of width w
   (plane strain): exact thin limit (Winkler modulus M/h, Johnson 1985 sec. 5.9) and thick limit (the 2D punch's logarithm;
   its constant c(nu) a quadratic fit to the finite-element solution of tests/test_cable_contact.py)"
  input Real h(unit = "m");
  input Real w(unit = "m");
  input Real modulus(unit = "Pa");
  input Real nu(unit = "1");
  output Real compliance(unit = "m2/N");
protected
  Real e_plane = modulus / (1 - nu ^ 2);
  Real m_constrained = modulus * (1 - nu) / ((1 + nu) * (1 - 2 * nu));
  Real c = 0.78962 + 1.72943 * nu - 4.93533 * nu ^ 2;
algorithm
  compliance := if h <= 0 then 0 else
    log(1 + 3.14159265358979323846 * e_plane / m_constrained * (h / w) + exp(2 * c) * (h / w) ^ 2) / (3.14159265358979323846 * e_plane);
end LayerCompliance;

function CrownArea
  "Area [m2] a round-tipped wedge (tip radius rho, half-angle beta, tip width w0) projects into a crown of curvature radius rho_c
   along the edge at the dent d: 2 a int_0^{pi/2} w(d cos^2 u) cos u du, a = sqrt(2 rho_c d), by the midpoint rule (48 nodes)"
  input Real d(unit = "m");
  input Real rho_c(unit = "m");
  input Real rho(unit = "m");
  input Real beta(unit = "rad");
  input Real w0(unit = "m");
  output Real area(unit = "m2");
protected
  Real h;
  Real cu;
  Real sum;
  Real h_t = rho * (1 - sin(beta));
algorithm
  sum := 0;
  if d > 0 then
    for j in 1:48 loop
      cu := cos((j - 0.5) * 3.14159265358979323846 / 2 / 48);
      h := d * cu * cu;
      sum := sum + (if h < h_t then 2 * sqrt(2 * rho * h - h * h) else w0 + 2 * (h - h_t) * tan(beta)) * cu;
    end for;
  end if;
  area := if d > 0 then 2 * sqrt(2 * rho_c * d) * sum * 3.14159265358979323846 / 2 / 48 else 0;
end CrownArea;

function CrownCompliance
  "Boussinesq's flat punch of the contact's area (Johnson 1985 sec. 3.8), the tip's own square w0^2 the least [m/N]"
  input Real area(unit = "m2");
  input Real w0(unit = "m");
  input Real modulus(unit = "Pa");
  input Real nu(unit = "1");
  output Real compliance(unit = "m/N");
algorithm
  compliance := sqrt(3.14159265358979323846) * (1 - nu ^ 2) / (2 * modulus * sqrt(max(area, w0 * w0)));
end CrownCompliance;

function CrownYieldDent
  "The dent D >= d at which a crown pressed to the penetration q flows: q - D = C(A(D)) H A(D) (bisection: the specification;
   model.c reaches the same root by safeguarded Newton)"
  input Real q(unit = "m");
  input Real d(unit = "m");
  input Real rho_c(unit = "m");
  input Real rho(unit = "m");
  input Real beta(unit = "rad");
  input Real w0(unit = "m");
  input Real modulus(unit = "Pa");
  input Real nu(unit = "1");
  input Real flow_pressure(unit = "Pa");
  output Real dent(unit = "m");
protected
  Real lo;
  Real hi;
  Real mid;
  Real area;
algorithm
  lo := d;
  hi := q;
  for k in 1:80 loop
    mid := 0.5 * (lo + hi);
    area := CrownArea(mid, rho_c, rho, beta, w0);
    if q - mid - CrownCompliance(area, w0, modulus, nu) * flow_pressure * area > 0 then
      lo := mid;
    else
      hi := mid;
    end if;
  end for;
  dent := 0.5 * (lo + hi);
end CrownYieldDent;

function BinAt "the 1-based bin under the angle theta"
  input Real theta(unit = "rad");
  input Real width(unit = "rad");
  input Real n;
  output Integer i;
algorithm
  i := integer(mod(floor((theta - 2 * 3.14159265358979323846 * floor(theta / (2 * 3.14159265358979323846))) / width), n)) + 1;
end BinAt;
