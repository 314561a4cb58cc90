# A centroid dataset at 24 m only (its other distance bands dropped).
"1.6": null
"11.3": null
