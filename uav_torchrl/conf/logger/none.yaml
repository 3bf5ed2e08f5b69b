# Only <run dir>/metrics.csv.
backend: none
name: null
