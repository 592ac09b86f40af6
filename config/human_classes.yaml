# A human phenotype gallery for `fd-active-recog classes build --prior human` (method C):
# twelve classes given by MakeHuman's macro modifiers in [0, 1] (unnamed ones at 0.5).
# The training block sizes the synthetic set: M poses x K cameras per class (paper: 50 x 50).
training:
  poses: 20
  cameras: 20
  perturbations: 20
  features: 2000
  trees: 10
  depth: 20
classes:
  - {name: slim_tall_man, shape: {gender: 0.95, weight: 0.15, height: 0.85}}
  - {name: heavy_short_man, shape: {gender: 0.95, weight: 0.9, height: 0.2}}
  - {name: muscular_man, shape: {gender: 1.0, muscle: 0.95, weight: 0.6}}
  - {name: average_man, shape: {gender: 0.9}}
  - {name: slim_tall_woman, shape: {gender: 0.05, weight: 0.15, height: 0.85}}
  - {name: heavy_short_woman, shape: {gender: 0.05, weight: 0.9, height: 0.2}}
  - {name: average_woman, shape: {gender: 0.1}}
  - {name: old_woman, shape: {gender: 0.1, age: 0.95, weight: 0.7}}
  - {name: old_man, shape: {gender: 0.9, age: 0.95, muscle: 0.2}}
  - {name: child, shape: {age: 0.2}}
  - {name: teen, shape: {age: 0.4, weight: 0.3}}
  - {name: odd_proportions, shape: {gender: 0.5, proportions: 0.0, weight: 0.5}}
