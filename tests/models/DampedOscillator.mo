model DampedOscillator
  "Mass and SpringDamper coupled as a master couples the two test FMUs: a damped oscillator with
   omega0 = sqrt(k/m) = 10 rad/s and zeta = d/(2 sqrt(k m)) = 0.05, released from x0 at rest:
   x(t) = x0 exp(-zeta omega0 t) (cos(omega_d t) + zeta/sqrt(1 - zeta^2) sin(omega_d t)),
   omega_d = omega0 sqrt(1 - zeta^2)."
  Mass mass(f = spring.f) "point mass";
  SpringDamper spring(x = mass.x, v = mass.v) "spring and damper to ground";
end DampedOscillator;
