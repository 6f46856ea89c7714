within;
model Gain "y = k u: one Real input fed through to one Real output (a benchmark model)"
  parameter Real k = 1.0 "gain";
  input Real u(start = 1.0) "input";
  output Real y "k u (direct feed-through)";
equation
  y = k * u;
end Gain;
