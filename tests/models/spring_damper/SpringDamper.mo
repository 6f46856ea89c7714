model SpringDamper
  "Linear spring and damper in parallel between a point and ground: f = -(k x + d v)"
  // Textbook model; round textbook parameter values (no device behind them).
  parameter Real k(unit = "N/m") = 100.0 "spring stiffness (spring relaxed at x = 0)";
  parameter Real d(unit = "N.s/m") = 1.0 "viscous damping coefficient";
  input Real x(unit = "m") "position of the attachment point";
  input Real v(unit = "m/s") "velocity of the attachment point";
  output Real f(unit = "N") "force of spring and damper on the attachment point";
equation
  f = -(k * x + d * v);
end SpringDamper;
