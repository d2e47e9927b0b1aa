# The stutter-jump command (paper Sec. IV): move down, pause, move up.
stroke_down: 0.008               # m, Delta_1 (x_a: 0 -> -0.008)
stroke_up: 0.008                 # m, Delta_2
pause: 0.06738544474393531       # s, delta_t = 0.75 / 11.13
