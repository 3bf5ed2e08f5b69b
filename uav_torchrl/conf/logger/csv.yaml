# TorchRL's CSVLogger under <run dir>/csv (metrics.csv is written in any case).
backend: csv
name: null
