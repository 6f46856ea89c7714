model Fmi3Types
  "Every FMI 3.0 scalar type fed through (input to output of the same type), Float64 arrays, and injectable faults"
  // A test model of FMI 3.0 importers, not part of the plant. Modelica has fewer types than FMI 3.0,
  // so this specification is as close as it goes: FMI 3.0's Float32 is a Real here (Modelica's Real
  // is double precision); Int8, UInt8, Int16, UInt16, UInt32, Int64 and UInt64 are Integers bounded by
  // min and max to their range where a 32-bit Integer holds it (Modelica has no unsigned and no 64-bit
  // integer: Int64 and UInt64 name their range in the description only); Binary, bytes, has no
  // Modelica type and is written as a String. The FMU's types are those of variables.toml.
  // What the FMU does at its FMI calls has no Modelica form and is specified in README.md: the faults
  // of fail_phase and fail_time, an instance name starting with fail_instantiate, and float64_out = NaN
  // from nonfinite_time on.
  type Color = enumeration(red, green, blue);
  input Real float64_in "Float64 input";
  input Real float32_in "Float32 input (FMI 3.0: single precision)";
  input Integer int8_in(min = -128, max = 127) "Int8 input";
  input Integer uint8_in(min = 0, max = 255) "UInt8 input";
  input Integer int16_in(min = -32768, max = 32767) "Int16 input";
  input Integer uint16_in(min = 0, max = 65535) "UInt16 input";
  input Integer int32_in "Int32 input";
  input Integer uint32_in(min = 0) "UInt32 input (FMI 3.0: 0 to 2^32 - 1)";
  input Integer int64_in "Int64 input (FMI 3.0: -2^63 to 2^63 - 1)";
  input Integer uint64_in(min = 0) "UInt64 input (FMI 3.0: 0 to 2^64 - 1)";
  input Boolean boolean_in "Boolean input";
  input String string_in "String input";
  input String binary_in "Binary input (FMI 3.0: bytes)";
  input Color enum_in "Enumeration input";
  input Real vector_in[3] "Float64 array input";
  parameter Real matrix_gain(unit = "1") = 1.0 "gain of matrix_out";
  parameter Real terminate_time(unit = "s") = 1e300 "the model ends the simulation here";
  parameter Integer fail_phase(min = 0, max = 8) = 0 "call made to fail (README.md)";
  parameter Real fail_time(unit = "s") = 0.0 "time from which fail_phase 3, 4, 5 and 7 fail";
  parameter Real nonfinite_time(unit = "s") = 1e300 "from this time on float64_out is NaN (README.md)";
  output Real float64_out "float64_in";
  output Real float32_out "float32_in";
  output Integer int8_out "int8_in";
  output Integer uint8_out "uint8_in";
  output Integer int16_out "int16_in";
  output Integer uint16_out "uint16_in";
  output Integer int32_out "int32_in";
  output Integer uint32_out "uint32_in";
  output Integer int64_out "int64_in";
  output Integer uint64_out "uint64_in";
  output Boolean boolean_out "boolean_in";
  output String string_out "string_in";
  output String binary_out "binary_in";
  output Color enum_out "enum_in";
  output Real vector_out[3] "2 vector_in";
  output Real matrix_out[2, 2] "[1, 2; 3, 4] matrix_gain";
equation
  float64_out = float64_in;
  float32_out = float32_in;
  int8_out = int8_in;
  uint8_out = uint8_in;
  int16_out = int16_in;
  uint16_out = uint16_in;
  int32_out = int32_in;
  uint32_out = uint32_in;
  int64_out = int64_in;
  uint64_out = uint64_in;
  boolean_out = boolean_in;
  string_out = string_in;
  binary_out = binary_in;
  enum_out = enum_in;
  vector_out = 2 * vector_in;
  matrix_out = [1, 2; 3, 4] * matrix_gain;
  when time >= terminate_time then
    terminate("terminate_time reached");
  end when;
end Fmi3Types;
