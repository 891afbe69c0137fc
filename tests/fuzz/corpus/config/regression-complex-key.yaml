ize_m:
 ? min_weight: 4.
