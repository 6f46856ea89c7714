model Mass
  "Point mass on a frictionless line (Newton's second law): der(x) = v, m der(v) = f"
  // Textbook model; round textbook parameter values (no device behind them).
  parameter Real m(unit = "kg") = 1.0 "mass";
  parameter Real x0(unit = "m") = 0.1 "position at the start time";
  parameter Real v0(unit = "m/s") = 0.0 "velocity at the start time";
  input Real f(unit = "N") "force on the mass along the line";
  output Real x(unit = "m", start = x0, fixed = true) "position";
  output Real v(unit = "m/s", start = v0, fixed = true) "velocity";
equation
  der(x) = v;
  m * der(v) = f;
end Mass;
