# The readings study (`rig study profiles/paper/study.yaml`): every reading of the paper that moves Table 3, over
# the paper's eight cases × DRC/ARC/ARNNC × seeds 1–3; the rule below picks the defaults profiles/paper/ ships.
# docs/readings.md explains each reading; README "Results" shows the winner.
schema_version: 1
name: paper_readings
description: "Readings of the paper's open points (docs/readings.md) on its eight cases"
suite: suite.yaml
controllers: [drc, arc, arnnc]
seeds: [1, 2, 3]
# Ranked by: fewest runs ending ERROR, then most cases × seeds with ARNNC < ARC < DRC, then most runs within 2× of
# the paper's s1rms, then most cases × seeds with ARNNC at or below the paper.
rule: [no_error, ordering, within_2x, arnnc_at_or_below_paper]
readings:
  - name: shipped
    description: "The profiles exactly as shipped (nothing reset, nothing set): must equal the winner."
    shipped: true
  - name: defaults
    label: "—"
    description: "The controllers' parameter defaults: Table 2, the model acceleration, tanh(v/0.01) at x̂2, TD h0 = 10 ms, Table 2 bounds for every payload, no valve dead band."
    literal: true
  - name: a24_td_h0_30ms
    label: A24
    description: "The TD filter factor of the usual reading, h0 = 30 ms (the paper gives none)."
    literal: true
    set: {td_h0_s: 0.03}
  - name: a26_friction_at_reference
    label: A26
    description: "The Coulomb term of the friction model at the reference velocity ẋ1r: ∂p/∂x2 loses the +Af/vf spike at rest."
    literal: false
    why: "at rest the spike makes ∂p/∂x2 positive, so the model acceleration of a piston pressed onto a cushion drives q to its limit and holds it there"
    set: {friction_at_reference: true}
  - name: a25_nn_in_acceleration
    label: A25
    description: "The p-network's estimate Ŵpᵀg added to the model acceleration x̂̇2 (ARNNC only)."
    literal: false
    why: "the network estimates an acceleration the model lacks; the paper leaves it out of x̂̇2"
    set_for: {arnnc: {nn_in_acceleration: true}}
  - name: a7_acc_td
    label: A7
    description: "ṗc's acceleration from a second TD on x̂2 (docs/controllers.md#alternative-p-dot, 1); ψ3 loses its acceleration entries."
    literal: false
    why: "a measured acceleration instead of a model one that is wrong under load"
    set: {acceleration_source: td}
  - name: a7_acc_reference
    label: A7
    description: "ṗc's acceleration taken as ẍ1r; ψ3 loses its acceleration entries."
    literal: false
    why: "the acceleration the piston should have; free of the model's bias"
    set: {acceleration_source: reference}
  - name: a7_acc_zero
    label: A7
    description: "No acceleration term in ṗc; ψ3 loses its acceleration entries."
    literal: false
    why: "the crudest reading of an uncalculable term"
    set: {acceleration_source: zero}
  - name: a7_acc_model_clamped
    label: A7
    description: "The model acceleration clipped to ẍ1r ± 2 m/s² in ṗc; ψ3 loses its acceleration entries."
    literal: false
    why: "keeps the model's value where it is plausible, bounds its bias on a cushion or under load"
    set: {acceleration_source: model_clamped, acceleration_clamp_mps2: 2.0}
  - name: a7_acc_td_k2_200
    label: A7
    description: "As a7_acc_td with k2 = 200: without the model acceleration's pressure feedback k2 = 1000 is not held."
    literal: false
    why: "the TD acceleration with a gain it can hold"
    set: {acceleration_source: td, k2: 200}
  - name: a7_acc_reference_k2_200
    label: A7
    description: "As a7_acc_reference with k2 = 200."
    literal: false
    why: "the reference acceleration with a gain it can hold"
    set: {acceleration_source: reference, k2: 200}
  - name: a13_theta1min_0.1
    label: A13
    description: "θ1 bounds that contain the loaded truth, θ1min = 0.1 (Table 2: 0.41), k2 = 1000 unchanged."
    literal: false
    why: "with 5 or 8 kg the true 1/M (0.15, 0.11) lies outside Table 2's bounds"
    set: {theta_min: [0.1, -10.5, -7.5, -7.5]}
  - name: a13_theta1min_0.1_k2_scaled
    label: A13
    description: "θ1min = 0.1 with k2 scaled to keep k2/θ1min (k2 = 244)."
    literal: false
    why: "the wider bound without quadrupling the robust gain k2/θ1min"
    set: {theta_min: [0.1, -10.5, -7.5, -7.5], k2_scaling: theta1min}
  - name: declared_payload
    label: A13
    description: "The declared payload enters the controllers' mass: θ1(0) and its bounds become 1/(1/θ1 + payload); k2 = 1000 unchanged (DRC's nominal mass is the cylinder plus the payload)."
    literal: false
    why: "a designer of a deterministic robust controller knows the mass he bolted on"
    set: {declared_payload_kg: "$plant.payload_kg"}
  - name: declared_payload_k2_scaled
    label: A13
    description: "As declared_payload, with k2 scaled to keep k2/θ1min."
    literal: false
    why: "the declared mass without raising the robust gain k2/θ1min with the moved bound"
    set: {declared_payload_kg: "$plant.payload_kg", k2_scaling: theta1min}
  - name: a19_valve_deadband
    label: A19
    description: "The inversion jumps a 0.1 V valve dead band (u_db_v; the paper mentions no dead zone)."
    literal: false
    why: "a proportional valve's spool overlap leaves a dead band around 5 V that the linear S(u) ignores"
    set: {u_db_v: 0.1}
  - name: declared_payload_k2_scaled+a26
    label: A13 + A26
    description: "declared_payload_k2_scaled and a26_friction_at_reference together."
    literal: false
    why: "the two departures that each fix one family of cases (loads; cushion lock)"
    set: {declared_payload_kg: "$plant.payload_kg", k2_scaling: theta1min, friction_at_reference: true}
  - name: declared_payload_k2_scaled+a19
    label: A13 + A19
    description: "declared_payload_k2_scaled and a19_valve_deadband together."
    literal: false
    why: "loads plus the valve dead band"
    set: {declared_payload_kg: "$plant.payload_kg", k2_scaling: theta1min, u_db_v: 0.1}
  - name: declared_payload_k2_scaled+a26+a19
    label: A13 + A26 + A19
    description: "declared_payload_k2_scaled, a26_friction_at_reference and a19_valve_deadband together."
    literal: false
    why: "the three departures together"
    set: {declared_payload_kg: "$plant.payload_kg", k2_scaling: theta1min, friction_at_reference: true, u_db_v: 0.1}

# arnnc_plus on the profiles as shipped: its defaults (all), every modification switched off in turn, and all off
# (= arnnc with the parameter defaults), against the shipped arc and arnnc.
variants:
  controller: arnnc_plus
  compare: [arc, arnnc]
  # every variant also on a long run and a heavy load, where some switches earn their place
  extra_seeds: [1, 2]
  extra_cases:
    - {name: long_load_8kg_160s, profile: load_8kg.yaml, description: "the 8 kg case for 160 s", overrides: [duration_s=160]}
    - name: load_12kg
      profile: sine_025hz.yaml
      description: "0.25 Hz with 12 kg, declared"
      overrides: [plant.payload_kg=12, "controller.params.arnnc_plus.declared_payload_kg=$plant.payload_kg"]
  items:
    - {name: all, description: "arnnc_plus as shipped"}
    - {name: no_stiff_position_loop, set: {k1_per_s: 25}}
    - {name: no_stiff_pressure_loop, set: {k3_per_s: 100}}
    - {name: no_fast_td, set: {td_h0_s: 0.01}}
    - {name: no_soft_velocity_loop, set: {k2: 1000}}
    - {name: no_fast_learning, set: {lambda_p: 0.5, lambda_q: 50}}
    - {name: no_coulomb_at_reference, set: {friction_at_reference: false}}
    - {name: no_load_aware_bounds, set: {k2_scaling: none}}
    - {name: no_valve_deadband, set: {u_db_v: 0}}
    - {name: no_leakage, set: {w_leakage_per_s: 0}}
    - {name: no_freeze, set: {freeze_on_saturation: false, freeze_pressure_margin_pa: 0, freeze_margin_m: 0}}
    - {name: no_networks_take_offsets, set: {sigma: [0.015, 5, 150, 150]}}
    - {name: no_supply_estimate, set: {ps_est_tau_s: 0}}
    - {name: no_spool_lag, set: {tau_spool_s: 0}}
    - {name: no_friction_estimate, set: {friction_adapt_n_per_m: 0}}
    - name: all_off
      description: "every switch off and no declared payload: arnnc with its parameter defaults"
      set: {k1_per_s: 25, k3_per_s: 100, td_h0_s: 0.01, k2: 1000, lambda_p: 0.5, lambda_q: 50,
            friction_at_reference: false, k2_scaling: none, u_db_v: 0, w_leakage_per_s: 0,
            freeze_on_saturation: false, freeze_pressure_margin_pa: 0, freeze_margin_m: 0,
            sigma: [0.015, 5, 150, 150], ps_est_tau_s: 0, tau_spool_s: 0, friction_adapt_n_per_m: 0,
            declared_payload_kg: 0}

# Cases the defaults were not chosen on. `{c}` in an override is each controller of this section that has the
# field; "$plant.payload_kg" is the case's payload. As in profiles/paper/load_*.yaml, a payload is declared to
# arnnc_plus, the one controller whose shipped defaults use the declaration.
generalisation:
  controllers: [arc, arnnc, arnnc_plus]
  seeds: [1, 4]
  cases:
    - {name: sine_0.1Hz_90mm, profile: sine_025hz.yaml, description: "0.1 Hz, 90 mm", overrides: [reference.frequency_hz=0.1]}
    - {name: sine_0.5Hz_30mm, profile: sine_05hz.yaml, description: "0.5 Hz, 30 mm", overrides: [reference.amplitude_m=0.03]}
    - name: sine_0.75Hz_60mm
      profile: sine_05hz.yaml
      description: "0.75 Hz, 60 mm"
      overrides: [reference.frequency_hz=0.75, reference.amplitude_m=0.06]
    - name: sine_1Hz_30mm
      profile: sine_05hz.yaml
      description: "1 Hz, 30 mm"
      overrides: [reference.frequency_hz=1.0, reference.amplitude_m=0.03]
    - name: sine_1Hz_60mm
      profile: sine_05hz.yaml
      description: "1 Hz, 60 mm (0.38 m/s)"
      overrides: [reference.frequency_hz=1.0, reference.amplitude_m=0.06]
    - name: step_60mm_4s
      profile: step.yaml
      description: "smoothed step ±60 mm, 4 s period, 0.5 s transitions"
      overrides: [reference.amplitude_m=0.06, reference.period_s=4, reference.rise_start_s=1, reference.fall_start_s=3, reference.transition_s=0.5]
    - name: load_3kg
      profile: sine_025hz.yaml
      description: "0.25 Hz, 3 kg bolted on (declared to arnnc_plus)"
      overrides: [plant.payload_kg=3, "controller.params.arnnc_plus.declared_payload_kg=$plant.payload_kg"]
    - name: load_6.5kg
      profile: sine_025hz.yaml
      description: "0.25 Hz, 6.5 kg bolted on (declared to arnnc_plus)"
      overrides: [plant.payload_kg=6.5, "controller.params.arnnc_plus.declared_payload_kg=$plant.payload_kg"]
    - name: load_6kg_declared_5
      profile: load_5kg.yaml
      description: "0.25 Hz, 6 kg bolted on, 5 kg declared to arnnc_plus"
      overrides: [plant.payload_kg=6]
    - name: load_12kg
      profile: sine_025hz.yaml
      description: "0.25 Hz, 12 kg bolted on (declared to arnnc_plus)"
      overrides: [plant.payload_kg=12, "controller.params.arnnc_plus.declared_payload_kg=$plant.payload_kg"]
    - name: long_load_8kg_160s
      profile: load_8kg.yaml
      description: "the 8 kg case run for 160 s (40 periods): estimates that drift show here"
      overrides: [duration_s=160]
    - name: long_sine_0.25Hz_160s
      profile: sine_025hz.yaml
      description: "the 0.25 Hz case run for 160 s"
      overrides: [duration_s=160]
    - name: long_disturbance_sine_160s
      profile: disturbance_sine.yaml
      description: "the sine-disturbance case run for 160 s (the disturbance still 12–24 s)"
      overrides: [duration_s=160]
    - name: realistic_sine_0.25Hz
      profile: sine_025hz.yaml
      description: "realistic preset (100 Hz spool), gains as shipped"
      overrides: [plant.preset=realistic]
    - name: realistic_sine_0.25Hz_gain_set
      profile: sine_025hz.yaml
      description: "realistic preset with the realistic gain set for all (k2 = 200, A26)"
      overrides: [plant.preset=realistic, "controller.params.{c}.k2=200", "controller.params.{c}.friction_at_reference=true"]
    - name: realistic_step_gain_set
      profile: step.yaml
      description: "realistic preset, smoothed step, realistic gain set"
      overrides: [plant.preset=realistic, "controller.params.{c}.k2=200", "controller.params.{c}.friction_at_reference=true"]
    - name: realistic_load_5kg_gain_set
      profile: load_5kg.yaml
      description: "realistic preset, 5 kg, realistic gain set"
      overrides: [plant.preset=realistic, "controller.params.{c}.k2=200", "controller.params.{c}.friction_at_reference=true"]

# Warm start against cold on the sinusoid cases without a disturbance (README "Warm start").
warm_start:
  controllers: [arc, arnnc, arnnc_plus]
  cases: [sine_0125hz, sine_025hz, sine_05hz, load_5kg, load_8kg]
  seeds: [1, 2, 3]
  train_seed_offset: 100
  goal_ratio: 5
  final_tolerance: 0.02
