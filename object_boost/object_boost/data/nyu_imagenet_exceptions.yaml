# Reviewed exceptions to the NYU name -> ImageNet-1000 mapping (read by `object-boost priors build`).
#
# The automatic mapping takes one WordNet synset per NYU name from the ScanNet label table and
# every ILSVRC-2012 class at or below it in WordNet (see object_boost/wordnet.py). An entry here
#   synset: nXXXXXXXX   replaces that synset ('' = none; the name then maps to `add` only)
#   add:    [...]       adds ImageNet classes WordNet files elsewhere
#   remove: [...]       drops ImageNet classes WordNet relates wrongly *for this purpose*
# and must say why. The question asked in review: "would a crop of this NYU object plausibly
# look like the photos of that ImageNet class?" Removals and additions that no longer match
# the WordNet result fail the build (stale entries cannot linger).
# Comments after wnids give the ImageNet class name.
version: 1
exceptions:

  # -- corrections of the ScanNet-derived mapping -------------------------------------------
  alarm:
    add: [n02708093, n03196217]         # analog clock, digital clock
    reason: ImageNet has no alarm-clock class; alarm clocks are photographed as analog or digital clocks.
  alarm clock:
    add: [n02708093, n03196217]         # analog clock, digital clock
    reason: ImageNet has no alarm-clock class; alarm clocks are photographed as analog or digital clocks.
  bag:
    synset: n02773037                   # bag.n.01 (a container)
    reason: ScanNet gives bag.n.06 (luggage), which has no ImageNet class below it; NYU bags are the general container sense (backpack, plastic bag, purse, ...).
  ball:
    synset: n02778669                   # ball.n.01 (game equipment)
    reason: ScanNet gives sports_equipment.n.01 (from "exercise ball"), which also covers barbells, balance beams and golf carts; NYU balls are balls.
  bar:
    remove: [n04264628]                 # space bar
    reason: WordNet puts the keyboard space bar under bar.n.03; NYU bars are bar counters and rails.
  blanket:
    add: [n04033995]                    # quilt
    reason: WordNet files quilt under bedclothes, not blanket; bed blankets look like ImageNet quilts.
  blinds:
    remove: [n04209239, n04418357]      # shower curtain, theater curtain
    reason: blind.n.03 covers any screening cover, curtains included; NYU blinds are window blinds (its curtains are separate names).
  book:
    add: [n07248320, n02840245, n06596364]  # book jacket, binder, comic book
    reason: WordNet files book jackets, binders and comic books as parts of or publications beside book.n.11, never below it; they are the ImageNet classes books are photographed as.
  books:
    synset: n02870526                   # book.n.11 (the physical object)
    add: [n07248320, n02840245, n06596364]  # book jacket, binder, comic book
    reason: Not in the ScanNet table (which spells it "book"); same reasoning as "book".
  bookshelf:
    add: [n02870880]                    # bookcase
    reason: bookshelf.n.01 is a single shelf in WordNet; bookcase is a sibling under furniture. NYU bookshelves are bookcases.
  shelves:
    add: [n02870880]                    # bookcase
    reason: ScanNet maps shelves to bookshelf.n.01 (a single shelf, no ImageNet class below); shelving units look like ImageNet bookcases.
  cabinet:
    add: [n03337140]                    # file (file cabinet)
    reason: WordNet files the filing cabinet under office furniture, not cabinet; ScanNet's "file cabinet" rows are cabinets.
  clothes:
    synset: n03051540                   # clothing.n.01
    remove: [n02916936, n03127747, n03379051, n03623198, n04162706, n02817516, n04532106, n03724870, n04584207]
    # bulletproof vest, crash helmet, football helmet, knee pad, seat belt, bearskin, vestment, mask, wig
    reason: ScanNet gives apparel.n.01, whose only ImageNet class is jean; clothing.n.01 is where ImageNet's garments are. Removed are protective gear, a car part, ceremonial dress and disguises, which are not the clothes lying around NYU rooms.
  column:
    remove: [n03837869, n04458633]      # obelisk, totem pole
    reason: Obelisks and totem poles are outdoor monuments; indoor columns and pillars do not look like those photos.
  computer:
    remove: [n04238763, n06359193]      # slide rule, web site
    reason: WordNet counts slide rules as computers, and ImageNet's web-site class is screenshots.
  container:
    synset: ''
    add: [n02747177, n02795169, n02909870, n02971356, n03127925, n03482405, n03764736, n03871628, n03908618, n03937543, n03958227, n03983396, n04204238, n04254120, n04476259, n04557648, n04560804]
    # ashcan, barrel, bucket, carton, crate, hamper, milk can, packet, pencil box, pill bottle,
    # plastic bag, pop bottle, shopping basket, soap dispenser, tray, water bottle, water jug
    reason: container.n.01 has 100 ImageNet classes below it, including every wheeled vehicle (WordNet's car is a container); replaced by the household containers among them.
  cup:
    add: [n07930864]                    # cup
    reason: ImageNet's "cup" class (n07930864, WordNet's punch-cup sense) is photos of cups; WordNet does not put it under mug.n.04.
  foosball table:
    remove: [n03179701]                 # desk
    reason: ScanNet gives table.n.02; a foosball table does not look like a desk (the pool-table class is kept as the nearest lookalike).
  ping pong table:
    remove: [n03179701]                 # desk
    reason: ScanNet gives table.n.02; a ping-pong table does not look like a desk (the pool-table class is kept as the nearest lookalike).
  heater:
    remove: [n04330267]                 # stove
    reason: The ImageNet stove class is the kitchen range; WordNet's heater link is the heating-stove sense.
  lamp:
    add: [n03637318]                    # lampshade
    reason: WordNet files lampshade as a part of a lamp, not a kind; lamps are mostly photographed (and classified) as lampshades.
  light:
    remove: [n04456115]                 # torch
    reason: NYU lights are ceiling and wall lights; ImageNet's torch class is hand-held torches.
  machine:
    remove: [n02666196, n02977058, n03000684, n03496892, n04238763, n04243546, n04428191, n06359193]
    # abacus, cash machine, chain saw, harvester, slide rule, slot, thresher, web site
    reason: machine.n.01 includes farm machinery, slot machines, ATMs and non-machines (abacus, slide rule, web site); the office and household machines are kept.
  mirror:
    remove: [n02965783]                 # car mirror
    reason: The only ImageNet mirror class is the car's rear-view mirror; NYU mirrors are wall and bathroom mirrors.
  monitor:
    add: [n03782006, n04152593]         # monitor, screen
    reason: ScanNet's monitor.n.04 has no ImageNet class below it; ImageNet's monitor and screen classes are computer displays filed elsewhere.
  oven:
    remove: [n03259280]                 # Dutch oven
    reason: ImageNet's Dutch-oven photos are cast-iron pots, not ovens.
  paper:
    remove: [n15075141]                 # toilet tissue
    reason: Loose paper in offices and homes does not look like toilet rolls; ImageNet has no sheet-of-paper class.
  person:
    synset: n00007846                   # person.n.01
    remove: [n10565667]                 # scuba diver
    reason: ScanNet gives person.n.02 (the human body). Of the three ImageNet people, the scuba diver is never indoors.
  plant:
    add: [n03991062]                    # pot (flowerpot)
    reason: House plants are photographed in flowerpots; ImageNet files the pot under container.
  plate:
    add: [n07579787]                    # plate
    reason: ImageNet's plate class is WordNet's food sense (a plate of food), not plate.n.04 (the dish).
  pot:
    synset: n03990474                   # pot.n.01 (cooking pot)
    reason: ScanNet's synset for its raw "pot" rows is sleeping_bag.n.01, an error in the table.
  purse:
    add: [n04026417]                    # purse
    reason: ScanNet gives bag.n.04 (a handbag sense); the ImageNet purse class is a different synset.
  railing:
    add: [n02788148]                    # bannister
    reason: WordNet files banisters beside railings, not below them.
  sign:
    remove: [n04149813]                 # scoreboard
    reason: Indoor signs do not look like stadium scoreboards.
  sink:
    add: [n04553703]                    # washbasin
    reason: WordNet files washbasin under basin (a vessel), not under sink (a plumbing fixture); NYU sinks are kitchen and bathroom sinks.
  table:
    add: [n03201208]                    # dining table
    remove: [n03982430]                 # pool table
    reason: The ImageNet dining-table class is filed under furniture, not table.n.02; pool tables have their own NYU name.
  tea kettle:
    add: [n04398044]                    # teapot
    reason: ImageNet has no kettle class; its nearest class is teapot.
  television:
    add: [n04404412]                    # television
    reason: ImageNet's television class is WordNet's television-system synset, not below ScanNet's display.n.06.
  toilet:
    add: [n04447861]                    # toilet seat
    reason: WordNet files the toilet seat as a part of a toilet; toilets are photographed as ImageNet toilet seats.
  trolley:
    synset: n03484083                   # handcart.n.01
    reason: ScanNet gives streetcar.n.01 (a tram); NYU trolleys are carts.
  window:
    add: [n04589890]                    # window screen
    reason: ImageNet has no window class; window screens are the nearest.

  # -- names the ScanNet table does not cover: WordNet synset found by its lemma, sense checked
  apple:
    synset: n07739125
    reason: Not in ScanNet; apple.n.01 (the fruit).
  bagel:
    synset: n07693725
    reason: Not in ScanNet; bagel.n.01.
  banana:
    synset: n07753592
    reason: Not in ScanNet; banana.n.02 (the fruit).
  barrel:
    synset: n02795169
    reason: Not in ScanNet; barrel.n.02 (cask).
  baseball:
    synset: n02799071
    reason: Not in ScanNet; baseball.n.02 (the ball).
  basketball:
    synset: n02802426
    reason: Not in ScanNet; basketball.n.02 (the ball).
  bassinet:
    synset: n02804414
    reason: Not in ScanNet; bassinet.n.01.
  binder:
    synset: n02840245
    reason: Not in ScanNet (no synset there); binder.n.03 (ring binder).
  bread:
    synset: n07679356
    reason: Not in ScanNet; bread.n.01.
  camera:
    synset: n02942699
    reason: Not in ScanNet; camera.n.01 (photographic camera).
  can opener:
    synset: n02951585
    reason: Not in ScanNet; can_opener.n.01.
  carton:
    synset: n02971356
    reason: Not in ScanNet; carton.n.02 (the box).
  cat:
    synset: n02121808
    reason: Not in ScanNet; domestic_cat.n.01 (the lemma "cat" also names wild cats, which are not indoors).
  cell phone:
    synset: n02992529
    reason: Not in ScanNet; cellular_telephone.n.01.
  coffee pot:
    synset: n03063689
    reason: Not in ScanNet; coffeepot.n.01.
  comforter:
    synset: n04033995
    reason: Not in ScanNet; quilt.n.01 (comforter).
  cooking pan:
    synset: n03880531
    reason: Not in ScanNet; pan.n.01 (cooking pan).
  corkscrew:
    synset: n03109150
    reason: Not in ScanNet; corkscrew.n.01.
  corn:
    synset: n12144580
    reason: Not in ScanNet; corn.n.02 (ImageNet's corn class).
  cradle:
    synset: n03125729
    reason: Not in ScanNet; cradle.n.01.
  cream:
    synset: n03128519
    reason: Not in ScanNet; ointment sense (bathroom creams; ImageNet sunscreen).
  crib:
    synset: n03131574
    reason: Not in ScanNet (no synset there); crib.n.01 (baby bed).
  crock pot:
    synset: n03133878
    reason: Not in ScanNet; crock_pot.n.01.
  dog:
    synset: n02084071
    reason: Not in ScanNet; dog.n.01 (every ImageNet dog breed).
  drum:
    synset: n03249569
    reason: Not in ScanNet; drum.n.01 (the instrument).
  envelopes:
    synset: n03291819
    reason: Not in ScanNet; envelope.n.01.
  eye glasses:
    synset: n04272054
    reason: Not in ScanNet; spectacles.n.01 (ImageNet sunglasses).
  flower:
    synset: n11669921
    reason: Not in ScanNet; flower.n.01 (ImageNet daisy, lady's slipper).
  flower pot:
    synset: n03991062
    reason: Not in ScanNet; pot.n.04 (flowerpot).
  fruit:
    synset: n07705931
    reason: Not in ScanNet; edible_fruit.n.01 (the lemma's fruit.n.01 also covers acorns, buckeyes and rapeseed).
  glove:
    synset: n03441112
    reason: Not in ScanNet; glove.n.02 (ImageNet mitten).
  hammer:
    synset: n03481172
    reason: Not in ScanNet; hammer.n.02 (the tool).
  hooks:
    synset: n03532672
    reason: Not in ScanNet; hook.n.04.
  hot dogs:
    synset: n07697537
    reason: Not in ScanNet; hotdog.n.02 (the food).
  ipod:
    synset: n03584254
    reason: Not in ScanNet; ipod.n.01.
  jeans:
    synset: n03594734
    reason: Not in ScanNet; jean.n.01.
  jersey:
    synset: n03595614
    reason: Not in ScanNet; jersey.n.03 (T-shirt).
  jug:
    synset: n03603722
    reason: Not in ScanNet; jug.n.01.
  kitchen utensil:
    synset: n03621049
    reason: Not in ScanNet; kitchen_utensil.n.01.
  kitchen utensils:
    synset: n03621049
    reason: Not in ScanNet; kitchen_utensil.n.01.
  knife:
    synset: n03623556
    reason: Not in ScanNet; knife.n.02 (the cutting tool).
  lamp shade:
    synset: n03637318
    reason: Not in ScanNet; lampshade.n.01.
  lemon:
    synset: n07749582
    reason: Not in ScanNet; lemon.n.01 (the fruit).
  lock:
    synset: n03682487
    reason: Not in ScanNet; lock.n.01 (the fastener).
  mask:
    synset: n03724870
    reason: Not in ScanNet; mask.n.01 (face mask, the sense of ImageNet's mask class).
  measuring cup:
    synset: n03733805
    reason: Not in ScanNet; measuring_cup.n.01.
  microphone:
    synset: n03759954
    reason: Not in ScanNet; microphone.n.01.
  modem:
    synset: n03777754
    reason: Not in ScanNet; modem.n.01.
  necklace:
    synset: n03814906
    reason: Not in ScanNet; necklace.n.01.
  orange:
    synset: n07747607
    reason: Not in ScanNet; orange.n.01 (the fruit).
  pen:
    synset: n03906997
    reason: Not in ScanNet; pen.n.01.
  pepper:
    synset: n07720442
    reason: Not in ScanNet; pepper.n.04 (sweet pepper; ImageNet bell pepper).
  perfume:
    synset: n03916031
    reason: Not in ScanNet; perfume.n.01.
  pineapple:
    synset: n07753275
    reason: Not in ScanNet; pineapple.n.02 (the fruit).
  plaque:
    synset: n02892201
    reason: Not in ScanNet; plaque.n.01 (memorial tablet; ImageNet brass is engraved plaques).
  quill:
    synset: n04033901
    reason: Not in ScanNet; quill.n.01 (quill pen).
  quilt:
    synset: n04033995
    reason: Not in ScanNet; quilt.n.01.
  radio:
    synset: n04041544
    reason: Not in ScanNet; radio.n.03 (the receiver).
  remote control:
    synset: n04074963
    reason: Not in ScanNet (no synset there); remote_control.n.01.
  ruler:
    synset: n04118776
    reason: Not in ScanNet; rule.n.12 (ruler).
  salt shaker:
    synset: n04131690
    reason: Not in ScanNet; saltshaker.n.01.
  scarf:
    synset: n04143897
    reason: Not in ScanNet; scarf.n.01 (ImageNet feather boa, stole).
  shopping baskets:
    synset: n04204238
    reason: Not in ScanNet; shopping_basket.n.01.
  shopping cart:
    synset: n04204347
    reason: Not in ScanNet; shopping_cart.n.01.
  shovel:
    synset: n04208210
    reason: Not in ScanNet; shovel.n.01.
  shower cap:
    synset: n04209133
    reason: Not in ScanNet; shower_cap.n.01.
  sleeping bag:
    synset: n04235860
    reason: Not in ScanNet; sleeping_bag.n.01.
  soccer ball:
    synset: n04254680
    reason: Not in ScanNet; soccer_ball.n.01.
  sock:
    synset: n04254777
    reason: Not in ScanNet; sock.n.01.
  spatula:
    synset: n04270147
    reason: Not in ScanNet; spatula.n.02 (the kitchen utensil).
  spoon:
    synset: n04284002
    reason: Not in ScanNet; spoon.n.01.
  spot light:
    synset: n04286575
    reason: Not in ScanNet; spotlight.n.02 (the lamp).
  squash:
    synset: n07715561
    reason: Not in ScanNet; squash.n.02 (the vegetable).
  tent:
    synset: n04411264
    reason: Not in ScanNet; tent.n.01 (play tents; ImageNet mountain tent).
  tissue:
    synset: n15074962
    reason: Not in ScanNet; tissue.n.02 (tissue paper).
  tricycle:
    synset: n04482393
    reason: Not in ScanNet; tricycle.n.01.
  utensil:
    synset: n04516672
    reason: Not in ScanNet; utensil.n.01 (household implements).
  utensils:
    synset: n04516672
    reason: Not in ScanNet; utensil.n.01 (household implements).
  vacuum cleaner:
    synset: n04517823
    reason: Not in ScanNet; vacuum.n.04.
  vegetable:
    synset: n07707451
    reason: Not in ScanNet; vegetable.n.01.
  vegetables:
    synset: n07707451
    reason: Not in ScanNet; vegetable.n.01.
  vessels:
    synset: n04531098
    reason: Not in ScanNet; vessel.n.03 (a container; the lemma's first sense is watercraft).
  wallet:
    synset: n04548362
    reason: Not in ScanNet; wallet.n.01.
  watch:
    synset: n04555897
    reason: Not in ScanNet; watch.n.01 (timepiece).
  wine:
    synset: n07891726
    reason: Not in ScanNet; wine.n.01 (ImageNet red wine is glasses and bottles of it).
  wine bottle:
    synset: n04591713
    reason: Not in ScanNet; wine_bottle.n.01.
