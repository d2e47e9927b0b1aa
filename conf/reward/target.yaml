# R2 = 1 / (|R1 - x_s| / x_s + 1). The paper writes x_s = 0.01 m; its Table II runs used 0.1 m.
name: target
target_height: 0.1   # m, x_s
