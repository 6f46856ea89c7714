model CablePlant
  "Insulated ACSR 150/20 conductor under the stripper blade: indentation, cutting, stiffness jump at the conductor, material unevenness, cable bending in series, axial stripped length"
  // The specification of the CablePlant FMU; model.c implements the same equations for ../framework.
  // Parameter defaults: DESIGN.md, "Plant parameters" table (the row is named in each description).
  constant Real pi = 3.14159265358979323846;
  constant Real golden_angle = 2.39996322972865332 "pi*(3 - sqrt(5)) [rad]: phase increment of the unevenness";
  // --- geometry (row "conductor ACSR 150/20 (paper Table 1)")
  parameter Real insulation_thickness(unit = "m") = 3.3e-3 "insulation thickness";
  parameter Real gap(unit = "m") = 1e-3 "blade start to insulation surface: the surface is at x = gap";
  parameter Real conductor_diameter(unit = "m") = 16.6e-3 "conductor (line) diameter under the insulation";
  parameter Real steel_core_diameter(unit = "m") = 5.56e-3 "steel core diameter (7 strands)";
  parameter Real steel_strand_diameter(unit = "m") = 1.85e-3 "steel strand diameter (7 strands, 1+6)";
  parameter Real aluminium_strand_diameter(unit = "m") = 2.78e-3 "aluminium strand diameter (24 strands, 9+15)";
  // --- bending (row "cable bending (paper Eq. 9)")
  parameter Real E_steel(unit = "Pa") = 200e9 "steel modulus (190-207 GPa)";
  parameter Real E_aluminium(unit = "Pa") = 62e9 "aluminium modulus (55-69 GPa)";
  parameter Real E_insulation(unit = "Pa") = 0.25e9 "insulation (XLPE) modulus (0.1-0.4 GPa)";
  parameter Real span(unit = "m") = 10e-3 "free span clamp to blade (0 = rigid)";
  // --- contact (rows "insulation contact", "conductor contact")
  parameter Real k_insulation(unit = "N/m") = 5e4 "insulation contact stiffness";
  parameter Real d_insulation(unit = "N.s/m") = 20 "insulation contact damping";
  parameter Real k_conductor(unit = "N/m") = 5e6 "conductor contact stiffness";
  parameter Real d_conductor(unit = "N.s/m") = 200 "conductor contact damping";
  parameter Real stiffness_scale(unit = "1") = 1 "tunable multiplier of the contact stiffness";
  // --- unevenness (chosen)
  parameter Real unevenness_amplitude(unit = "1") = 0.05 "amplitude a of the stiffness multiplier 1 + a n(s)";
  parameter Real unevenness_wavelength(unit = "m") = 0.8e-3 "longest wavelength; the others are divided by the golden ratio";
  parameter Integer seed = 1 "seed of the unevenness phases phi_k = seed k golden_angle";
  // --- cutting (row "insulation cutting")
  parameter Boolean cutting = true "insulation cutting on";
  parameter Real cutting_resistance(unit = "N") = 60 "F_cut";
  parameter Real c_cut(unit = "N.s/m") = 1e4 "cut-rate coefficient";
  // --- axial stripping (chosen)
  parameter Real rotation_speed(unit = "rev/s") = 0 "tunable blade rotation speed";
  parameter Real pitch(unit = "m/rev") = 5e-3 "axial advance per revolution";
  parameter Real residue_tolerance(unit = "m") = 5e-5 "the cut is through when residue < this";
  parameter Real solver_step(unit = "s") = 1e-4 "sampling period of the damage peak hold (the FMU's substep)";
  // --- bending stiffness, Eq. 9: EI = sum E_i I_i about the cable axis (rings: n (I_own + A r^2 / 2))
  final parameter Real A_st = pi * steel_strand_diameter ^ 2 / 4;
  final parameter Real I_st = pi * steel_strand_diameter ^ 4 / 64;
  final parameter Real A_al = pi * aluminium_strand_diameter ^ 2 / 4;
  final parameter Real I_al = pi * aluminium_strand_diameter ^ 4 / 64;
  final parameter Real r_al1 = steel_core_diameter / 2 + aluminium_strand_diameter / 2 "inner Al layer (9)";
  final parameter Real r_al2 = r_al1 + aluminium_strand_diameter "outer Al layer (15)";
  final parameter Real I_steel = 7 * I_st + 6 * A_st * steel_strand_diameter ^ 2 / 2 "1 + 6 strands at r = d";
  final parameter Real I_aluminium = 24 * I_al + A_al * (9 * r_al1 ^ 2 + 15 * r_al2 ^ 2) / 2;
  final parameter Real I_insulation = pi / 64 * ((conductor_diameter + 2 * insulation_thickness) ^ 4 - conductor_diameter ^ 4);
  parameter Real EI(unit = "N.m2") = E_steel * I_steel + E_aluminium * I_aluminium + E_insulation * I_insulation
    "bending stiffness (paper Eq. 9)";
  parameter Real compliance_bend = span ^ 3 / (3 * EI) "cantilever compliance [m/N]";
  parameter Real k_bend(unit = "N/m") = if span > 0 then 3 * EI / span ^ 3 else 1e30 "cantilever stiffness";
  // --- inputs and outputs
  input Real x(unit = "m") "blade position (positive into the cable)";
  input Real v(unit = "m/s") "blade speed";
  output Real f(unit = "N") "contact force (compressive positive)";
  output Real depth(unit = "m") "blade penetration below the original surface, net of bending";
  output Real cut_depth(unit = "m", start = 0, fixed = true) "depth of the cut groove";
  output Real conductor_damage(unit = "m") "peak penetration into the conductor";
  output Integer layer "0 gap, 1 insulation, 2 conductor";
  output Real residue(unit = "m") "insulation left under the blade";
  output Real stripped_length(unit = "m", start = 0, fixed = true) "axial stripped length";
  output Real contact_stiffness(unit = "N/m") "tangent stiffness df_el/de of the series contact";
  output Real bending_deflection(unit = "m") "cable deflection f_el / k_bend";
  Real s(unit = "m") "nominal blade depth below the original surface (argument of the unevenness)";
  Real unevenness(unit = "1") "stiffness multiplier 1 + a n(s)";
  Real kappa(unit = "1") "stiffness_scale * unevenness";
  Real e(unit = "m") "rigid-cable indentation below the cut surface";
  Real e_c(unit = "m") "indentation e at which the blade reaches the conductor";
  Real k_layer(unit = "N/m")
    "stiffness of the remaining layer: k_insulation T / residue (Winkler layer E A / r; k_insulation is the full layer's)";
  Real f_el(unit = "N") "elastic contact force";
  Real penetration(unit = "m") "blade net of bending minus conductor surface";
  discrete Real damage_hold(unit = "m", start = 0, fixed = true) "sampled peak hold";
equation
  s = x - gap;
  unevenness = 1 + unevenness_amplitude * (sin(2 * pi * s / unevenness_wavelength + seed * golden_angle)
    + sin(2 * pi * s / (unevenness_wavelength / 1.618033988749895) + seed * 2 * golden_angle)
    + sin(2 * pi * s / (unevenness_wavelength / 2.618033988749895) + seed * 3 * golden_angle)) / 3;
  kappa = stiffness_scale * unevenness;
  residue = insulation_thickness - cut_depth;
  k_layer = k_insulation * insulation_thickness / max(residue, 1e-6);
  e = x - gap - cut_depth;
  e_c = residue * (1 + kappa * k_layer * compliance_bend);
  f_el = if e <= 0 then 0
    elseif e <= e_c then kappa * k_layer * e / (1 + kappa * k_layer * compliance_bend)
    else kappa * (k_layer * residue + k_conductor * (e - residue)) / (1 + kappa * k_conductor * compliance_bend);
  layer = if e <= 0 then 0 elseif e <= e_c then 1 else 2;
  contact_stiffness = if e <= 0 then 0
    elseif e <= e_c then kappa * k_layer / (1 + kappa * k_layer * compliance_bend)
    else kappa * k_conductor / (1 + kappa * k_conductor * compliance_bend);
  f = if e <= 0 then 0
    elseif e <= e_c then max(f_el + d_insulation * v, 0)
    else max(f_el + d_conductor * v, 0);
  bending_deflection = compliance_bend * f_el;
  depth = max(x - gap - bending_deflection, 0);
  penetration = max(x - gap - bending_deflection - insulation_thickness, 0);
  der(cut_depth) = if cutting and cut_depth < insulation_thickness and f > cutting_resistance
    then (f - cutting_resistance) / c_cut else 0;
  der(stripped_length) = if residue < residue_tolerance then rotation_speed * pitch else 0;
  when sample(solver_step, solver_step) then
    damage_hold = max(pre(damage_hold), penetration);
  end when;
  conductor_damage = max(damage_hold, penetration);
end CablePlant;
