# A centroid dataset at 11.3 m only (its other distance bands dropped): placed on its `bands` key,
#   - /bands@data_overrides.street_sim.bands: "11.3"
"1.6": null
"24": null
