# gdil sweep examples/sweep_fs.yaml [--backend ray] [--out DIR]
# Grasp-detection safety factor f_s against the K-loop bound K_max, on the
# same 20 seeded random scenes of 3-5 objects (6 settings x 20 seeds = 120 trials).
name: fs-kmax
seeds: 20                  # or a list [0, 3, 7], or {first: 100, count: 20}
objects: 3-5               # N, "LO-HI" or [LO, HI]
variants: [gdil]           # ablations: no-optimizer, no-gmm-criteria, no-dtw, lwr-only
grid:                      # every combination of the listed values
  grasp.f_s: [1.0, 1.25, 1.5]
  grasp.k_max: [6, 8]
# settings:                # or/and an explicit list (combined with every grid point)
#   - {id: small-swarm, pso.n_particles: 40, pso.omega_max: 0.4}
#   - {id: few-kernels, dmp.n_basis: 15}
