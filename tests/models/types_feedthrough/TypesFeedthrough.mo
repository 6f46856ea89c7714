model TypesFeedthrough
  "Every FMI 2.0 type fed through (input to output of the same type), der(x) = -x, and injectable faults"
  // A test model of FMU importers, not part of the plant. What the FMU does at its FMI calls has no
  // Modelica form and is specified in README.md: the faults of fail_phase and fail_time, an instance
  // name starting with fail_instantiate, real_out = NaN from nonfinite_time on, and counter (the
  // completed communication steps; 0 here).
  type Color = enumeration(red, green, blue);
  input Real real_in "Real input without a unit";
  input Integer int_in "Integer input";
  input Boolean bool_in "Boolean input";
  input String string_in "String input";
  input Color enum_in "Enumeration input";
  parameter Real real_gain(unit = "1") = 1.0 "gain from real_in to real_out";
  parameter Integer int_offset = 0 "offset from int_in to int_out";
  parameter Boolean bool_invert = false "whether bool_out is the negation of bool_in";
  parameter String string_prefix = "" "text put before string_in in string_out";
  parameter Color enum_param = Color.green "an Enumeration parameter";
  parameter Real terminate_time(unit = "s") = 1e300 "the model ends the simulation here";
  parameter Integer fail_phase(min = 0, max = 8) = 0 "call made to fail (README.md)";
  parameter Real fail_time(unit = "s") = 0.0 "time from which fail_phase 3, 4, 5 and 7 fail";
  parameter Real nonfinite_time(unit = "s") = 1e300 "from this time on real_out is NaN (README.md)";
  output Real real_out "real_in * real_gain";
  output Integer int_out "int_in + int_offset";
  output Boolean bool_out "bool_in xor bool_invert";
  output String string_out "string_prefix followed by string_in";
  output Color enum_out "enum_in";
  output Color enum_param_out "enum_param";
  Real x(unit = "1", start = 1.0, fixed = true) "decaying state";
  output Real x_out(unit = "1") "x";
  output Integer counter "completed communication steps (co-simulation only)";
equation
  real_out = real_in * real_gain;
  int_out = int_in + int_offset;
  bool_out = (bool_in and not bool_invert) or (not bool_in and bool_invert);
  string_out = string_prefix + string_in;
  enum_out = enum_in;
  enum_param_out = enum_param;
  der(x) = -x;
  x_out = x;
  counter = 0;
  when time >= terminate_time then
    terminate("terminate_time reached");
  end when;
end TypesFeedthrough;
