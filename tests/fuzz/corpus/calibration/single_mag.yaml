hard_iron_uT: [12.5, -3.25, 40]
soft_iron: [[1.02, 0.01, 0], [0.01, 0.98, 0.002], [0, 0.002, 1.0]]
residual_uT: 0.41
coverage: 0.93
