# Bundled VHF collar models (docs/site.md, "Collar models").
#
# Each model: the pulse width and the pulse periods it switches between.
# These are nominal classes of the common VHF wildlife transmitters
# (mammal collars with a mortality sensor, activity collars, small bird and
# bat tags), in the ranges the manufacturers' catalogues give; an individual
# collar's programmed rates are on its data sheet: give them in the site
# file (pulse_width_s, period_s, rates) when they differ. Rates are pulse
# periods in seconds (60 / pulses per minute).
#
# rates: active (the animal moves), resting (activity sensor: no motion for
# a while), mortality (no motion for hours: the collar speeds up so a
# tracker hears it is dead). A model without a mode lacks that sensor.
models:
  mammal_mortality_40ppm:
    description: large-mammal collar, 40 ppm, mortality doubles the rate
    pulse_width_s: 0.020
    rates: {active: 1.5, mortality: 0.75}
  mammal_mortality_30ppm:
    description: large-mammal collar, 30 ppm, mortality 60 ppm
    pulse_width_s: 0.025
    rates: {active: 2.0, mortality: 1.0}
  mammal_activity_60ppm:
    description: activity collar, 60 ppm moving, 40 ppm resting, 80 ppm mortality
    pulse_width_s: 0.020
    rates: {active: 1.0, resting: 1.5, mortality: 0.75}
  small_mammal_45ppm:
    description: small-mammal / possum collar, 45 ppm, mortality 90 ppm
    pulse_width_s: 0.018
    rates: {active: 1.333, mortality: 0.667}
  bird_tag_50ppm:
    description: small bird or bat glue-on tag, 50 ppm, no sensor
    pulse_width_s: 0.015
    rates: {active: 1.2}
  paper_sim:
    description: the GyroCopter paper's simulated tag (18 ms, 60 ppm)
    pulse_width_s: 0.018
    rates: {active: 1.0}
