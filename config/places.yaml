# Place label sets ("domains") for place categorization, semantic mapping and planning.
#
# A domain lists the place classes a robot can meet in one kind of environment. The order of
# the classes is the order of every probability vector, map layer and colour table.
#
# Per class:
#   display_name  text for legends (default: the name with spaces)
#   colour        [R, G, B], 0-255, used in label maps and RViz markers
#   prior         domain-prior weight (paper eq. 4): 0 = impossible here; positive weights are
#                 normalised to sum to 1 (default 1.0)
#   categories    network vocabulary -> category names (as in the category files, without the
#                 leading "/x/"); the class likelihood is the sum of their probabilities. A
#                 category may feed only one class of a domain.
#   forest        name of a one-vs-all classifier (learned with `semantic-perception learn`)
#                 that provides this class, for places the network does not know
#
# Category names are checked against the shipped Places205 and Places365 lists
# (semantic_perception/semantic_perception/data/).
version: 1
default_domain: office
unknown_colour: [128, 128, 128]

domains:
  office:
    description: >-
      A workplace floor: offices along corridors, a kitchen or kitchenette, meeting rooms
      and a lobby. The default domain of the demo world and the planner's office schedule.
    classes:
      office:
        colour: [255, 127, 0]
        categories:
          places205: [office]
          places365: [office, office_cubicles]
      corridor:
        colour: [178, 223, 138]
        categories:
          places205: [corridor]
          places365: [corridor]
      kitchen:
        display_name: kitchen / kitchenette
        colour: [51, 160, 44]
        # Places365 has no kitchenette category; its kitchen covers both.
        categories:
          places205: [kitchen, kitchenette]
          places365: [kitchen]
      conference_room:
        colour: [106, 61, 154]
        categories:
          places205: [conference_room]
          places365: [conference_room]
      lobby:
        colour: [253, 191, 111]
        categories:
          places205: [lobby, reception]
          places365: [lobby, reception, elevator_lobby]

  campus:
    description: >-
      The 13 classes of the paper's QUT Gardens Point campus experiment (Suenderhauf et al.,
      ICRA 2016, Sec. IV-A); every other Places205 class has prior 0.
    classes:
      corridor:
        colour: [178, 223, 138]
        categories:
          places205: [corridor]
          places365: [corridor]
      classroom:
        colour: [227, 26, 28]
        categories:
          places205: [classroom]
          places365: [classroom, lecture_room]
      office:
        colour: [255, 127, 0]
        categories:
          places205: [office]
          places365: [office, office_cubicles]
      parking_lot:
        display_name: parking lot
        colour: [202, 178, 214]
        # Places205 has no parking garage class; the paper's "parking garage" environment
        # was recognised as parking_lot.
        categories:
          places205: [parking_lot]
          places365: [parking_lot, parking_garage/indoor, parking_garage/outdoor]
      restaurant:
        colour: [106, 61, 154]
        categories:
          places205: [restaurant]
          places365: [restaurant]
      food_court:
        display_name: food court
        colour: [251, 154, 153]
        categories:
          places205: [food_court]
          places365: [food_court]
      kitchen:
        colour: [177, 89, 40]
        categories:
          places205: [kitchen]
          places365: [kitchen]
      kitchenette:
        colour: [51, 160, 44]
        # No Places365 equivalent: with a Places365 network this class can only come from a
        # one-vs-all classifier (add `forest: kitchenette` after learning one).
        categories:
          places205: [kitchenette]
      lobby:
        colour: [253, 191, 111]
        categories:
          places205: [lobby]
          places365: [lobby]
      supermarket:
        colour: [255, 255, 153]
        categories:
          places205: [supermarket]
          places365: [supermarket]
      clothing_store:
        display_name: clothing store
        colour: [31, 120, 180]
        categories:
          places205: [clothing_store]
          places365: [clothing_store]
      botanical_garden:
        display_name: botanical garden
        colour: [166, 206, 227]
        categories:
          places205: [botanical_garden]
          places365: [botanical_garden]
      coffee_shop:
        display_name: coffee shop
        colour: [141, 211, 199]
        categories:
          places205: [coffee_shop]
          places365: [coffee_shop]
