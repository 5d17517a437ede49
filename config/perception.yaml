# Place categorization (semantic_perception): network, preprocessing, one-vs-all classifiers,
# Bayes filter and the place_categorizer node. Read once into typed objects by
# semantic_perception.perception_config; node parameters and CLI options of the same names
# override these values. Relative paths are relative to the current directory.
version: 1

network:
  # .caffemodel (Places205: places205CNN_iter_300000.caffemodel) or a PyTorch checkpoint
  # (alexnet_places365.pth.tar). No weights ship with the project; empty = must be given.
  weights: ''
  architecture: auto          # auto | caffe | torchvision_alexnet
  prototxt: ''                # Caffe deploy definition, e.g. places205CNN_deploy.prototxt
  mean: ''                    # Caffe mean image (.binaryproto); empty: mean_values
  mean_values: [105.487823486, 113.741088867, 116.060394287]   # per channel, BGR, 0-255
  mean_mode: channel          # channel (per-channel average of the mean image) | image
  categories: ''              # empty: the shipped Places205/365 list matching the class count
  vocabulary: auto            # auto | places205 | places365 | another key of places.yaml
  device: cpu                 # cpu | cuda | cuda:N
  precision: float32          # float32 (exact) | bfloat16 (faster on AMX / AVX512-BF16 CPUs;
                              # deviates from float32, bench/perception.py prints by how
                              # much) | auto (bfloat16 where the CPU computes it natively)
  threads: 0                  # torch intra-op threads; 0 = all cores available
  batch_size: 32              # images per forward pass for offline classification

preprocessing:
  # auto: the reference recipe of the weight family (places365_csail for the Places365
  # PyTorch release, torchvision for ImageNet AlexNets, caffe for .caffemodel weights) |
  # places365_csail | torchvision | caffe | caffe_10crop (Caffe's 10-crop average) |
  # squeeze (the paper: whole image to the input size) | center_crop | tiles (wide images)
  mode: auto

domain:
  places_config: ''           # empty: the shipped config/places.yaml
  domain: ''                  # empty: its default_domain

classifiers:
  directory: ''               # one-vs-all forests (<name>.forest.npz); empty: none
  poll_period_s: 2.0          # the node rescans the directory this often [s]
  # Forests that no class of the domain names (places.yaml `forest:`) are ignored with a log
  # line; true appends them as extra classes (this changes the published label list, which
  # the mapper must then be configured with).
  append_unlisted: false
  appended_prior: 1.0         # prior weight of an appended class

training:                     # semantic-perception learn
  trees: 100
  max_depth: 0                # 0 = grow until leaves are pure
  min_samples_leaf: 1
  negative_ratio: 10.0        # negatives per tree = ratio x positives
  held_out: 0.2               # fraction kept aside for the printed AUC
  seed: 0

filter:
  stay_probability: 0.95      # per processed frame; see docs/perception.md for the bound

node:
  image_transport: raw        # raw (image, sensor_msgs/Image) | compressed (image/compressed)
  max_rate_hz: 10.0           # newest image processed at most this often; 0 = every image
  reset_on_time_jump_s: 1.0   # reset the filter when image stamps go back by more than this
  publish_overlay: false      # also publish place_overlay (sensor_msgs/Image, rgb8)
  overlay_top_k: 3
