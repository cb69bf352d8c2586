# Half of an extends cycle (see cycle.yaml).
extends: cycle.yaml
