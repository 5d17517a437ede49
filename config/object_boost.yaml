# Object boost (object_boost package): object classifications on proposals, re-weighted by
# p(object | place) priors from NYU Depth V2 ground truth (paper, Sec. V-A, eq. 6).
# See docs/object_boost.md. Relative paths are relative to this file; '' = not set / shipped.
version: 1

priors:
  # Prior table written by `object-boost priors build`; '' = the shipped NYU 40-class table
  # (object_boost/object_boost/data/object_priors_nyu40.json). Build an 894-name table from
  # nyu_depth_v2_labeled.mat with `object-boost priors build --mat FILE --out FILE`.
  table: ''
  # Prior of every ImageNet class that never occurs in the place's NYU scenes or has no NYU
  # counterpart (the paper's "small but non-zero default"); must be below 1/1000.
  default_probability: 1.0e-4
  # map: eq. (6) with the MAP place; soft: sum over places of p(c | x) p(x | I).
  mode: map

# Place classes of config/places.yaml -> the NYU Depth V2 scene types whose images make up
# their object prior (statistics pooled over the list). [] = neutral: NYU has no such place,
# so the prior is uniform and boosting leaves the classifier's ranking unchanged. Every class
# of a domain must be listed. Scene types with no labelled image in the table (e.g. cafe and
# conference_room in the shipped test-split table) add nothing until a table built from the
# full dataset has them.
places:
  office:
    office: [office, computer_lab, printer_room]
    corridor: []                       # NYU has no corridors
    kitchen: [kitchen, office_kitchen]
    conference_room: [conference_room, classroom]
    lobby: [reception_room, foyer, student_lounge]
  campus:
    corridor: []                       # NYU has no corridors
    classroom: [classroom, study_room]
    office: [office, computer_lab, printer_room]
    parking_lot: []                    # outdoor: not in NYU
    restaurant: [cafe, dining_room]
    food_court: [cafe, dining_room]
    kitchen: [kitchen]
    kitchenette: [office_kitchen, kitchen]
    lobby: [reception_room, foyer, student_lounge]
    supermarket: []                    # no NYU store type is close
    clothing_store: []
    botanical_garden: []               # outdoor: not in NYU
    coffee_shop: [cafe, dining_room]

# Object proposals (EdgeBoxes-style, object_boost/proposals.py).
proposals:
  max_boxes: 100          # proposals classified per frame
  max_side: 320           # working resolution, longest side [px]
  step: 0.2               # sliding-window step, fraction of the box side
  scale_ratio: 1.4        # ratio between successive box sides
  min_box_area: 0.005     # smallest box, fraction of the image area
  max_aspect_ratio: 3.0
  beta: 0.75              # NMS IoU
  edge_min: 0.1           # weakest edge used, fraction of the strongest
  kappa: 1.5              # perimeter normalisation exponent
  gamma: 2.0              # edge-group affinity exponent
  candidates: 4000        # boxes scored exactly after the integral-image pre-score
  refine: 300             # best boxes improved by local search
  max_groups: 1000        # edge groups kept (strongest first): bounds the scoring cost

# The ImageNet AlexNet (loaded with the perception package's loaders; no weights ship).
classifier:
  weights: ''             # alexnet-owt-*.pth (torchvision) or bvlc_reference_caffenet.caffemodel
  format: auto            # auto (from the file name) | torchvision | caffe
  prototxt: ''            # Caffe deploy .prototxt, when the .caffemodel needs one
  categories: ''          # '' = the shipped synset_words.txt (1000 ImageNet synsets)
  mean: ''                # '' = the weights' convention; "B,G,R" (0-255) or a .binaryproto
  device: cpu             # cpu | cuda
  batch_size: 100         # crops per forward pass (best of 10-100 in bench/object_boost.py)
  precision: float32      # float32 (exact) | bfloat16 | auto (bfloat16 where the CPU
                          # computes it natively: AMX / AVX512-BF16)
  inference: exact        # exact: every box crop through the whole network | shared_trunk:
                          # conv trunk once per frame, boxes read off conv5 (faster, approximate;
                          # agreement figures in docs/object_boost.md)
  preprocessing: auto     # auto: the weights' reference recipe on each crop (torchvision for
                          # alexnet-owt, caffe for .caffemodel) | squeeze (R-CNN warp) | ...
  trunk_sides: [320, 640] # shared_trunk: long side of each image-pyramid level [px], each
                          # computed only over the regions its boxes need; [320, 640, 1280,
                          # 2560]: better agreement, ~6x the trunk's pixels (docs)

detections:
  top_k: 5                # classes reported per box, before and after boosting
  context: 0.1            # margin around each box before cropping, fraction of its size
  dedup_iou: 0.9          # a box with IoU > this with a better one is merged into it
