# TorchRL's CSVLogger in <run dir>/csv/<run name>/ (metrics.csv is written in any case).
backend: csv
name: null
