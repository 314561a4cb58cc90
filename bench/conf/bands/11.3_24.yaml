# A centroid dataset at 11.3 m and 24 m (the 1.6 m band dropped).
"1.6": null
