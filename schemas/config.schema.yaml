$schema: "https://json-schema.org/draft/2020-12/schema"
description: >
  Configuration of the hybrid-map workflow. Every field has a default here, and
  this file is the one place defaults live: the Python stages read them from
  the validated config and the native binaries' own defaults are tested
  against them (tests/contracts/test_binary_defaults.py). Beyond this schema,
  workflow/lib/config_check.py requires `integer` keys to be integers (not
  100.0) within 32 bits, and refuses duplicated keys in the config files.
type: object
additionalProperties: false
required: [scenes]

definitions:
  path:
    type: string
    minLength: 1

  synthetic:
    type: object
    description: >
      Render a synthetic photo-like scene instead of reading photos, with exact
      ground truth (workflow/scripts/render_synthetic.py, README "Synthetic
      scenes"). Preset `courtyard` (the embedded default): a few textured
      planes seen from an arc of cameras. Preset `street`: a winding street
      wall of `num_facades` facades (6-14 m wide, 6-16 m high, each with its
      own texture, side walls where the setbacks differ, a ground strip each)
      seen by `num_mapping` cameras walking along the street at eye height
      (8-10.5 m from the facades, sweeping +-20 deg of yaw), queries between
      neighbouring mapping cameras. Every other option applies to both.
    additionalProperties: false
    properties:
      preset:
        type: string
        enum: [courtyard, street]
        default: courtyard
        description: Scene layout (see above).
      num_mapping:
        type: integer
        minimum: 3
        default: 12
        description: Mapping cameras.
      num_facades:
        type: integer
        minimum: 0
        default: 0
        description: >
          Street only (an error for courtyard): facades along the street; 0
          picks one facade per 8 mapping cameras (at least 2): the street is
          about 10 m per facade, the cameras spread evenly over it but 5 m at
          either end (about 1.2 m apart at 100 cameras and more), and every
          facade is in about 8 or more consecutive photos. Fewer cameras per
          facade thin the overlap.
      num_queries:
        type: integer
        minimum: 0
        default: 4
        description: Query cameras (placed between mapping cameras).
      width:
        type: integer
        minimum: 64
        default: 640
      height:
        type: integer
        minimum: 48
        default: 480
      num_planes:
        type: integer
        minimum: 1
        maximum: 6
        default: 3
        description: Courtyard only (the street ignores it); textured planes (ground, facades, ...).
      focal_factor:
        type: number
        exclusiveMinimum: 0
        default: 0.9
        description: Focal length as a fraction of the image width.
      texture_size:
        type: integer
        minimum: 256
        default: 2048
        description: >
          Texture resolution of each plane along its longer side, in texels.
          The street builds a plane's texture when a photo first sees it and
          keeps at most 1 GiB of them (about 60 planes at 2048).
      supersampling:
        type: integer
        minimum: 1
        maximum: 4
        default: 2
        description: >
          Rays per pixel along each axis (supersampling^2 per pixel) on top of
          the mip-mapped texture lookup. Render time grows with its square:
          1 is 4x faster and still alias-free inside the planes (only the
          silhouettes are not antialiased).
      seed:
        type: integer
        default: 0
      jpeg_quality:
        type: integer
        minimum: 50
        maximum: 100
        default: 95

  scene:
    type: object
    additionalProperties: false
    description: >
      A scene is photos (`images`), a rendered synthetic scene (`synthetic`), or
      an existing COLMAP reconstruction (`colmap_model` + `database` + `images`).
    properties:
      images:
        $ref: "#/definitions/path"
        description: Folder of mapping photos.
      synthetic:
        $ref: "#/definitions/synthetic"
      queries:
        $ref: "#/definitions/path"
        description: >
          Folder of query photos, or a text file listing names inside `images`
          to hold out as queries (held-out images never enter the map). A
          folder that is, lies inside, or holds copies of the mapping photos
          is an error.
      intrinsics:
        $ref: "#/definitions/path"
        description: Known cameras, `name MODEL width height params...`.
      reference_poses:
        $ref: "#/definitions/path"
        description: >
          Poses `name qw qx qy qz tx ty tz` (cam_from_world) of at least 3
          mapping images in a reference frame; the SfM model is Sim3-aligned to
          their centres and (unless every rotation is the identity, i.e.
          positions only) their orientations. An empty file is an error.
      ground_truth:
        $ref: "#/definitions/path"
        description: Query poses in the same format, used only for scoring.
      colmap_model:
        $ref: "#/definitions/path"
        description: Existing COLMAP model folder (binary or text); skips SfM.
      database:
        $ref: "#/definitions/path"
        description: COLMAP database matching `colmap_model` (for descriptors).
    oneOf:
      - required: [synthetic]
        not: {anyOf: [{required: [images]}, {required: [colmap_model]}, {required: [database]}]}
      - required: [images]
        not: {anyOf: [{required: [synthetic]}, {required: [colmap_model]}, {required: [database]}]}
      - required: [images, colmap_model, database]
        not: {required: [synthetic]}

properties:
  scenes:
    type: object
    minProperties: 1
    propertyNames:
      pattern: "^[A-Za-z0-9][A-Za-z0-9_.-]*$"
    additionalProperties:
      $ref: "#/definitions/scene"
    description: Scenes by name; each scene is its own wildcard value.

  sfm:
    type: object
    additionalProperties: false
    default: {}
    properties:
      max_image_size:
        type: integer
        minimum: 64
        default: 1600
        description: Images are downscaled so their longer side is at most this (SIFT).
      max_num_features:
        type: integer
        minimum: 100
        default: 8192
        description: >
          SIFT features per photo at most (COLMAP's default 8192), for query
          photos and for the mapping photos of scenes with up to
          `exhaustive_max_images` of them (large_set_max_num_features above).
      large_set_max_num_features:
        type: integer
        minimum: 100
        default: 4096
        description: >
          SIFT features per mapping photo at most when a scene has more than
          `exhaustive_max_images` mapping photos (the smaller of this and
          max_num_features; set it to max_num_features to keep one limit).
          4096 at 1,600 px is COLMAP's medium-quality preset. Why: matching a
          pair costs features^2 and a large set is matched by retrieval, so
          build time is photos x neighbours x features^2. On the 1,000-photo
          street (1024 x 768, 2 cores; tests/benchmarks/bench_sfm_scale.py)
          8192 features took 12 min to extract and 29 min to match 14,155
          pairs, and mapping registered 21 photos a minute, on course for
          over 90 minutes; at 4096 the photos went to map.h5 in 71 minutes
          (82 beside a CI run; README "SfM matching and mapping"). Photos
          added to a model get
          the limit of the set's new size.
      matcher:
        type: string
        enum: [auto, exhaustive, retrieval, sequential, vocab_tree, spatial]
        default: auto
        description: >
          Which image pairs are matched. auto (default): exhaustive up to
          `exhaustive_max_images` mapping images, retrieval above. exhaustive:
          every pair (N (N - 1) / 2). retrieval: each image with its
          `retrieval_neighbours` most similar images by bag-of-visual-words
          tf-idf, over a vocabulary trained on the scene's own SIFT descriptors
          (workflow/lib/retrieval_pairs.py; at most N k pairs); photos added to
          a mapped scene are matched with their retrieved neighbours only.
          sequential: each image with the next `sequential_overlap` by name
          order. vocab_tree: COLMAP's retrieval with the tree file
          `vocab_tree_path`. spatial: each image with its `spatial_neighbours`
          nearest images by EXIF GPS position (COLMAP's spatial matcher);
          fails naming the images without GPS.
      exhaustive_max_images:
        type: integer
        minimum: 2
        default: 100
        description: >
          matcher auto: exhaustive matching up to this many mapping images,
          retrieval above. Retrieval (k = 20) matched 672 of exhaustive's 1176
          pairs on DTU scan 37 (49 images; about 0.7 N k pairs), so it saves a
          factor of about (N - 1) / 28: ~3.5x at 100 images, ~9x at 250. Below
          100 exhaustive costs minutes and keeps every pair (README "SfM
          matching and mapping"). Also the largest number of photos added at
          once that are matched with each other exhaustively (above it, by
          retrieval among themselves too).
      retrieval_neighbours:
        type: integer
        minimum: 1
        default: 20
        description: >
          matcher retrieval: partners ranked by tf-idf similarity per image
          (k); the pair list is the union of the per-image lists, each pair
          once (at most N k pairs). At 20 the pairs held 95% of the pairs that
          exhaustive matching verified with >= 100 inliers on DTU scan 37, at
          10 77%.
      retrieval_vocabulary_size:
        type: integer
        minimum: 4
        default: 4096
        description: >
          matcher retrieval: words of the vocabulary, a two-level k-means tree
          of b x b words (b = ceil(sqrt(size))) trained on a seeded sample of
          at most 100K of the database's SIFT descriptors (seed: sfm.seed;
          fewer words when the scene has fewer descriptors than words).
          A descriptor's word costs 2 b distances. On DTU scan 37 (49 images)
          at k = 20, 4096 words cover 95% of the pairs exhaustive matching
          verifies with >= 100 inliers, 1024 words 89%.
      spatial_neighbours:
        type: integer
        minimum: 1
        default: 20
        description: matcher spatial - nearest images by GPS position matched per image.
      sequential_overlap:
        type: integer
        minimum: 1
        default: 10
        description: Neighbours matched per image by the sequential matcher.
      vocab_tree_path:
        type: [string, "null"]
        default: null
        description: COLMAP vocabulary tree file for the vocab_tree matcher (required by it).
      min_registered_fraction:
        type: number
        minimum: 0
        maximum: 1
        default: 0.0
        description: Fail the scene if the largest model registers fewer images than this fraction.
      refine_known_intrinsics:
        type: boolean
        default: false
        description: Let bundle adjustment refine cameras given in `intrinsics`.
      mapper:
        type: string
        enum: [incremental, global]
        default: incremental
        description: >
          incremental (default): COLMAP's incremental mapper. global: GLOMAP
          (pycolmap.global_mapping: rotation averaging, then global
          positioning and bundle adjustment), on the same matches. Known
          intrinsics stay fixed and Sim3 alignment to reference_poses follows
          in both. Photos added to a mapped scene are registered into the
          stored model by the incremental mapper either way; changing the
          mapper remaps from scratch on the stored matches.
      full_rebuild:
        type: boolean
        default: false
        description: >
          Rebuild from scratch even when the previous run's database and model
          could be extended with the new photos.
      add_global_bundle_adjustment:
        type: boolean
        default: false
        description: >
          When adding photos to the previous model: run COLMAP's incremental
          pipeline from it, which ends with a global bundle adjustment of the
          whole model. Default false: the new photos are registered with
          triangulation and local bundle adjustment of their neighbourhood
          only (20 photos added to the 1,000-photo street: 36 s of mapping
          instead of over 10 minutes, the same camera-centre errors).
      seed:
        type: integer
        default: 0
        description: >
          Random seed of COLMAP's RANSAC and mapper. With mapping_threads 1 the
          same photos and settings give the same model, point for point.
      mapping_threads:
        type: integer
        minimum: 0
        default: 1
        description: >
          Threads of the mapper (incremental or global; 0: the rule's
          threads). Default 1 because COLMAP's mapping on several threads is
          not repeatable: two runs on the same database and seed, 2 threads,
          gave fountain-P11 7,940 and 7,945 points, and the maps built on
          them differ; on one thread every run gave 7,940. On 2 cores one
          thread took as long: 15 s a run either way for fountain's 8 mapping
          photos, 39.7 s against 42.2 s on 2 threads for DTU scan37's 33.
          Feature extraction and matching keep the rule's threads: images get
          their database ids in name order before extraction (not in the
          order the threads finish), and every pair's verification RANSAC is
          seeded with `seed`.
      max_alignment_error:
        type: number
        exclusiveMinimum: 0
        default: 0.05
        description: >
          With `reference_poses`: fail the scene when the RMS distance between
          the Sim3-aligned SfM camera centres and the reference centres exceeds
          this fraction of the reference cameras' extent (largest distance
          between two of them); the message names the residual and the worst
          images. A good model is far below (about 1e-4 on the synthetic scene,
          6e-4 on the Strecha fountain).
      max_alignment_rotation_error:
        type: number
        exclusiveMinimum: 0
        default: 5.0
        description: >
          With `reference_poses` that carry orientations (not all identity):
          fail the scene when an aligned camera's orientation differs from its
          reference by more than this many degrees. The alignment uses the
          orientations as well as the centres.

  publish:
    type: object
    additionalProperties: false
    default: {}
    description: >
      Publishing of finished maps by ops/publish_map.py (and the
      nightly rebuild): versioned copies under `dir` with a `current` symlink.
    properties:
      dir:
        $ref: "#/definitions/path"
        default: maps
        description: >
          Folder of published maps (`{dir}/{scene}/{version}.h5`, sidecar
          `{version}.json`, symlink `current`), relative to the working directory.
      keep:
        type: integer
        minimum: 1
        default: 5
        description: Published versions kept per scene (the current one is always kept).
      max_registration_drop:
        type: number
        minimum: 0
        maximum: 1
        default: 0.05
        description: >
          Refuse a map whose registered fraction of the queries (eval.json) is
          lower than the published map's by more than this.
      max_recall_drop:
        type: number
        minimum: 0
        maximum: 1
        default: 0.05
        description: >
          Refuse a map whose recall at any threshold of eval.json is lower than
          the published map's by more than this.

  # The blocks below are filled in by the stages that read them.
  descriptors:
    type: object
    additionalProperties: false
    default: {}
    description: >
      Per-point descriptors (stage average_descriptors, schemas/descriptors_h5.md).
    properties:
      mode:
        type: string
        enum: [integer_mean, integer_mean_per_word]
        default: integer_mean
        description: >
          integer_mean: one descriptor per point, the mean of its observations'
          SIFT descriptors rounded to integers (halves up). integer_mean_per_word:
          one integer mean per visual word its observations fall in (Active
          Search "int. mean / vw"; uses the vocabulary and vocabulary.trees /
          checks / seed).
  vocabulary:
    type: object
    additionalProperties: false
    default: {}
    description: >
      Visual vocabulary (stage train_vocabulary, schemas/vocabulary_h5.md) and
      word assignment (stages assign_words, average_descriptors per-word mode,
      and query features).
    properties:
      policy:
        type: string
        enum: [shared, per_scene]
        default: shared
        description: >
          Which vocabulary each scene uses (workflow/rules/common.smk
          `vocabulary_file`, the one place this is decided). shared (default):
          one vocabulary for every scene of the config, trained on the photos
          of `train_scenes` (empty: all scenes) into
          results/_shared/vocabulary.h5; a device holding N maps needs it once,
          so eval.json `device_bytes` counts 1/N of it per scene. per_scene:
          each scene trains its own on its photos (counted whole). A given
          `path` overrides both. Measured on the four shared scenes (hybrid at
          1.5% / 3%, README "Vocabulary policy"): the shared vocabulary
          registers as many queries as per-scene ones of the same size at a
          fraction of the device bytes. Trade-off: adding a scene retrains the
          shared vocabulary and so rebuilds every map (photos added to a
          training scene do so only beyond `retrain_growth`); give
          `train_scenes` or `path` to keep maps stable.
      path:
        type: [string, "null"]
        default: null
        description: >
          An existing vocabulary.h5 used by every scene instead of training one
          (train_vocabulary is then not run; `policy` and `train_scenes` are
          ignored; device_bytes counts 1/N of it for N scenes).
      train_scenes:
        type: array
        items: {type: string}
        default: []
        description: >
          policy shared: the scenes (names in `scenes`) whose photos train the
          shared vocabulary, which every scene uses; empty (default): all
          scenes of the config. Must be empty with policy per_scene.
      size:
        type: integer
        minimum: 0
        default: 0
        description: >
          Number of visual words; 0 (default): the size rule of
          train_vocabulary, words = clamp(round(P / points_per_word),
          min_size, max_size) with P the 3D points of the training scenes
          (plugins/src/hybridmap/stages/train_vocabulary.h
          `VocabularySizeForPoints`). Why: a word must stay specific enough
          for multi-matches against compressed points (a few points of a
          scene per word), while its bytes (128 B a word, counted in
          device_bytes) must stay well below the maps it serves. An explicit
          size above the number of training descriptors is an error.
      points_per_word:
        type: integer
        minimum: 1
        default: 100
        description: Size rule (size 0) - training scene points per word.
      min_size:
        type: integer
        minimum: 1
        default: 250
        description: Size rule (size 0) - fewest words.
      max_size:
        type: integer
        minimum: 1
        default: 6000
        description: >
          Size rule (size 0) - most words (6000: the hybrid-compression
          paper's generic vocabulary).
      max_training_descriptors:
        type: integer
        minimum: 1
        default: 500000
        description: >
          Cap on the observation descriptors sampled (uniformly, without
          replacement, over all training scenes) for k-means. Must be >= the
          number of words.
      iterations:
        type: integer
        minimum: 1
        default: 20
        description: Maximum Lloyd iterations (stops early when no assignment changes).
      init:
        type: string
        enum: [random, kmeans++]
        default: random
        description: >
          k-means initialisation: `size` distinct random training descriptors,
          or k-means++ (exact, O(training descriptors x size); for small
          vocabularies).
      seed:
        type: integer
        minimum: 0
        default: 0
        description: Seed of sampling, initialisation and the randomized kd-trees.
      trees:
        type: integer
        minimum: 1
        default: 16
        description: Randomized kd-trees over the word centres (training and assignment).
      checks:
        type: integer
        minimum: 1
        default: 1024
        description: >
          Word centres the randomized kd-forest compares per descriptor when
          assigning words. 1024 finds the exact nearest of 6K words for ~96%
          of SIFT-like synthetic descriptors in the unit test. Whenever
          scanning all words costs no more than the forest at this many
          checks, every word is scanned instead, which is exact: vocabulary
          size <= (checks + trees) x 48 words with AVX-512 VNNI (24 with
          AVX2, 12 otherwise), so with the defaults vocabularies up to ~50K
          words are assigned exactly (plugins/src/hybridmap/retrieval/word_assigner.h;
          speed on 1.9M points: tests/benchmarks/bench_descriptors.py).
      training_checks:
        type: integer
        minimum: 1
        default: 64
        description: Word centres compared per descriptor in the k-means assignment step.
      tree_branching:
        type: integer
        minimum: 0
        default: 0
        description: >
          Branching factor of the vocabulary tree over the words (>= 2). 0
          (default): 10 or 16, whichever the query descent (beam 3) scores in
          fewer 8-lane blocks, of equal blocks the one with fewer levels: a
          node's children and a leaf's words take whole blocks, so 16
          children fill two where 10 leave 6 lanes idle, but 16 adds levels
          later. Over the size rule's 250-6,000 words: 16 for 250-399 and
          from 1,024 on, 10 for 400-1,023. On the shared
          scenes' 352 words, DTU scan37 at 1.5% took 5.0 instead of 6.6 ms of
          word assignment a query, registrations within a query at every
          budget (plugins/src/hybridmap/retrieval/vocabulary.h).
      tree_levels:
        type: integer
        minimum: 0
        maximum: 6
        default: 0
        description: >
          Coarse levels of the vocabulary tree (tree_branching^l nodes on level
          l: 10, 100, 1000), used by the query word descent and Active Search's
          3D-to-2D matching. 0 (default): the deepest level l >= 1 with
          tree_branching^l <= words / 4 (leaves hold >= 4 words on average;
          3 for 6,000 words, 2 for 400-3,999 with branching 10; with 16, 2
          for 1,024-16,383, 1 below), so that the
          node centres (128 B each) stay a small part of the file.
      retrain_growth:
        type: number
        minimum: 0
        default: 0.1
        description: >
          A trained vocabulary is kept (copied from its copy next to it,
          `<vocabulary>.previous.h5`, instead of training) while it was trained
          with the same options on the same scenes, none of which lost
          observations, and their observations grew by less than this fraction
          since; 0: train on every run. Why: training samples at most
          `max_training_descriptors` observations (500K of 4.35M for 1,020
          street photos), so a few added photos change the sample little, while
          a retrained vocabulary changes every word id: every map that uses it
          is rebuilt and every device holding it downloads it again. On the
          1,000-photo street (tests/benchmarks/bench_sfm_scale.py --add 20)
          training took 75 s of the 300 s an addition took; keeping the
          vocabulary, with the faster export, the addition takes 169 s (3.9%
          of the 71-minute build). A build from
          scratch trains on all photos, so a map grown photo by photo can use
          a vocabulary that a fresh build would not. Counts are compared, not
          contents: photos replaced under their old names keep the vocabulary
          when the counts allow (plugins/src/hybridmap/stages/train_vocabulary.h
          `RetrainReason`).
  compression:
    type: object
    additionalProperties: false
    default: {}
    description: >
      Stage `compress` (plugins/tools/compress.cc): which scene points the
      map keeps under a byte budget (schemas/map_h5.md). Camposeco et al.,
      CVPR 2019, Section 3, and the baselines it is compared with.
    properties:
      method:
        type: string
        enum: [hybrid, kcover, kcd, random, none]
        default: hybrid
        description: >
          hybrid: weighted K-cover over image cells with the word-occupancy
          weight, plus compressed (position + word) points. kcover: Li et al.
          2010, K-cover over whole images. kcd: Cao & Snavely 2014 style,
          K-cover weighted by explicit descriptor distances. random: uniformly
          random full points. none: every point full (uncompressed
          reference). All but none spend the same byte budget.
      budget:
        # A number (the numeric bounds apply) or a string (the pattern applies).
        type: [number, string]
        exclusiveMinimum: 0
        exclusiveMaximum: 1
        pattern: '^\s*([0-9]+\.?[0-9]*|\.[0-9]+)([eE][-+]?[0-9]+)?\s*(%|B|kB|KB|MB|GB|KiB|MiB|GiB)\s*$'
        default: 0.015
        description: >
          Map size (the whole map.h5 file): a fraction of the uncompressed
          map's bytes (every point stored full), 0 < b < 1, e.g. 0.015; a
          percentage, e.g. "1.5%"; or a size with a unit: "200000B", "50kB" or
          "50KB" (decimal, 1 kB = 1000 B), "1.5MB" (10^6 B), "1GB", or binary
          "64KiB" (1024 B), "MiB", "GiB". Units are case-sensitive ("50kb" is
          refused: b would be bits); a bare number >= 1 is refused (a size
          needs a unit). Parsed by `compress` (ParseBudget in
          plugins/src/hybridmap/compression/compression.h), which also refuses a
          budget below the map's fixed bytes. Ignored by method none.
      cells_per_image:
        type: integer
        minimum: 1
        default: 4
        description: >
          q, equal-area cells per database image (rows x cols, rows the
          largest divisor of q not above sqrt(q): 4 is 2x2). hybrid only.
      min_cell_points:
        type: integer
        minimum: 0
        default: 4
        description: >
          hybrid: fewest selected observations a grid cell should get from
          the full-point budget. When the budget affords an image fewer than
          cells_per_image x min_cell_points observations (n t / I, as in
          budget_cover), images are split into clamp(floor(n t / (I x
          min_cell_points)), 1, cells_per_image) cells; 0 keeps
          cells_per_image cells at every budget. With one or two selected
          points per cell the cover puts a point into every cell, short
          tracks included, where whole images keep the long tracks a query
          shares: DTU scan37 at 0.3% of the point bytes registers 11 of 16
          queries with 2x2 cells and 15 with whole images
          (tests/benchmarks/bench_operating_point.py --budget-basis points).
      K:
        type: integer
        minimum: 1
        default: 100
        description: >
          Selected points each database image should see; hybrid requires
          ceil(K / q) per cell, kcover and kcd K per image (capped by
          budget_cover).
      budget_cover:
        type: boolean
        default: true
        description: >
          All K-cover methods (hybrid, kcover, kcd): cap the points a cell /
          image needs at what the full-point budget can cover, clamp(floor(n
          t / E), 1, need) with n the full points the budget holds at their
          mean cost, t the mean observations per point and E the cells /
          images; each covering round then covers every element a little and
          the rounds repeat. Without it, K = 100 at a budget of a few percent
          asks for far more than the budget holds and the greedy keeps
          taking long-track points of the best-connected images (templeRing
          at 3%: 12 of 15 queries registered instead of 15, the two weakly
          covered ones with 5-6 matches; tests/benchmarks/bench_operating_point.py).
      beta:
        type: integer
        minimum: 1
        default: 10
        description: >
          Selected full points per visual word at which the weight
          alpha = 1 - |selected in word| / beta reaches zero. hybrid only.
      full_share:
        type: number
        exclusiveMinimum: 0
        maximum: 1
        default: 0.75
        description: >
          Share of the point budget spent on full points (hybrid); the rest,
          and whatever full selection leaves unspent, goes to compressed points.
      compressed_order:
        type: string
        enum: [cover, track, occupancy]
        default: cover
        description: >
          hybrid: which of the points left after full selection become
          compressed points. cover: a greedy cover of the database images,
          each image to see the compressed observations the budget holds at
          the mean track length, a point's gain its observations in images
          not yet covered times its word's weight 1 - (compressed points
          selected in the word) / beta; track: each word's point of most
          observing images first, then lower scene-wide word occupancy;
          occupancy: the paper's order (Section 3.2), lowest word occupancy
          first, then more images. A compressed point adds an inlier only
          when the query sees it: by track length alone the compressed
          points gather where the tracks are long (templeRing at 0.75% of the
          point bytes: 0-3 compressed points seen by 6 of its 32 images,
          49-70 by 11) and queries there register on full points alone.
          On the four shared scenes, every image a query once (tests/
          benchmarks/bench_operating_point.py --query-split all), cover
          registered 906 hybrid queries against 885 for track at 0.5-10% of
          the map bytes (one more than 5 degrees off either way) and 1,492
          against 1,415 at 0.05-3% of the point bytes (10 off against 3, 8 of
          them templeRing's at 0.35-0.75%); templeRing's B90 is 1.5% of the
          map bytes instead of 2%, 0.75% of the point bytes instead of
          1.25%. A query of the 1.9M-point synthetic map at 1.5% gets 29K
          multi-matches instead of 12K.
      kcd_distance:
        type: number
        exclusiveMinimum: 0
        default: 200.0
        description: >
          kcd only: L2 distance between uint8 SIFT descriptors (norm ~512) at
          and above which a candidate is not penalised; the weight is
          min(1, distance to the nearest selected descriptor / kcd_distance).
      position_tolerance:
        type: number
        minimum: 0
        default: 1.0e-4
        description: >
          Largest rounding of the stored point positions, as an angle
          (radians) at the scene's median observation depth. Positions are
          stored on a 16-bit grid over the scene points' bounding box (6
          bytes a point instead of 12 as float32: a compressed point costs 10
          bytes instead of 16, a full point 139 + 1 per image instead of 145)
          when the grid's worst rounding, half its step's diagonal, stays
          within this angle, and as float32 otherwise (a scene whose bounding
          box is very large for its viewing distances: a long street, far
          outlier points); the compress log says which ("positions: ...").
          1e-4 rad is 0.15 px at a 1,500 px focal length, against RANSAC's
          3.2 px inlier threshold. 0: always float32. All methods, the
          uncompressed reference included.
      seed:
        type: integer
        minimum: 0
        default: 0
        description: Seed of the tie-breaking ranks and of method random.
  localization:
    type: object
    additionalProperties: false
    default: {}
    description: >
      Stage `localize` (plugins/tools/localize.cc): VPS matching (Sattler et
      al., TPAMI 2017, Sec. 3) against the map's full points, multi-matches
      against its compressed points, and multi-match RANSAC with co-visibility
      sampling (Camposeco et al., CVPR 2019, Sec. 4): P3P for known / EXIF
      cameras, P4Pf for guessed ones, then Levenberg-Marquardt refinement. Query word
      assignment descends the vocabulary tree by default (query_assignment).
    properties:
      query_assignment:
        type: string
        enum: [tree, forest, exact]
        default: tree
        description: >
          Word assignment of the query features. tree: descent of the
          vocabulary tree of vocabulary.h5 (Nister & Stewenius; what Active
          Search uses), keeping query_tree_beam nodes per level, then the
          nearest of the words under the kept leaves (~110 comparisons per
          feature instead of 6,000 at 6K words with branching 10, 3 levels,
          beam 3);
          forest: the kd-forest of the map's words (vocabulary.trees / seed)
          with query_checks; exact: the exact scan of all words (the map's
          words are assigned this way). Measured on the shared scenes in
          tests/benchmarks/bench_matching.py.
      query_tree_beam:
        type: integer
        minimum: 1
        default: 3
        description: >
          query_assignment tree: nodes kept per tree level (1 = greedy
          descent); more finds the exact word more often at proportional cost.
          3 since the balanced vocabulary tree (leaves of <= 6 words at 6,000
          words): it splits dense regions of words that plain k-means kept in
          one large leaf, so beam 2 finds the exact word less often (DTU
          scan37: 63% against 68% with the plain tree; beam 3: 74% at 0.34 us
          a feature) and registered 96 instead of 98 of 100 queries on the
          1.9M-point synthetic map (beam 3: 98).
      query_checks:
        type: integer
        minimum: 1
        default: 64
        description: >
          query_assignment forest: word centres compared per query descriptor. The map's words use
          vocabulary.checks (exact or near-exact, once per map); a query must
          be fast, and a query feature put in a neighbouring word only loses
          its match (Active Search visits 10 leaves of a 100K vocabulary). As
          for vocabulary.checks, small vocabularies (<= (query_checks +
          vocabulary.trees) x 48 words with AVX-512 VNNI) are scanned exactly
          instead, at no extra cost.
      mode:
        type: string
        enum: [hybrid, active_search]
        default: hybrid
        description: >
          Localization method: hybrid (VPS + multi-matches, Camposeco et al.)
          or active_search (Sattler et al., TPAMI 2017: VPS + 3D-to-2D
          matching of the 3D neighbours of every 2D-to-3D match, visibility
          filtering, P3P / 6-point DLT; serves the full points of any map, all
          points of method none). Both share ratio_test, max_num_matches and
          the RANSAC / refinement keys.
      active_search_strategy:
        type: string
        enum: [combined, direct, afterwards]
        default: combined
        description: >
          Active Search prioritisation (Sec. 4): combined (features and 3D
          candidates in one queue ordered by search cost), direct (a match's
          candidates before 2D-to-3D search resumes) or afterwards (3D-to-2D
          search only after all features).
      active_search_num_neighbors:
        type: integer
        minimum: 0
        default: 200
        description: N_3D, nearest 3D points proposed for 3D-to-2D matching per 2D-to-3D match (0 = VPS only).
      active_search_ratio_test:
        type: number
        exclusiveMinimum: 0
        maximum: 1
        default: 0.6
        description: Ratio test of 3D-to-2D matching (two nearest query features).
      active_search_level_small:
        type: integer
        minimum: 1
        default: 2
        description: >
          Vocabulary-tree level whose nodes group the query features for
          3D-to-2D matching when the query has fewer than
          active_search_level_feature_threshold features (2 = 100 nodes with
          branching 10); clamped to the tree's depth.
      active_search_level_large:
        type: integer
        minimum: 1
        default: 3
        description: The same level for queries with at least active_search_level_feature_threshold features.
      active_search_level_feature_threshold:
        type: integer
        minimum: 0
        default: 5000
        description: Feature count from which active_search_level_large is used.
      active_search_point_filter:
        type: boolean
        default: true
        description: >
          Point filter (Sec. 5): drop a 3D-to-2D candidate that shares no
          observing image (camera set) with the matched point.
      active_search_ransac_prefilter:
        type: boolean
        default: true
        description: >
          RANSAC pre-filter (Sec. 5): keep only the matches in the largest
          connected component of the matches' visibility subgraph.
      active_search_camera_sets:
        type: boolean
        default: true
        description: >
          Both filters on camera sets instead of images: each image with those
          of its active_search_camera_set_k nearest images whose viewing
          directions differ by at most active_search_camera_set_max_angle,
          reduced by greedy set cover.
      active_search_camera_set_k:
        type: integer
        minimum: 0
        default: 10
        description: k, nearest images (camera centres) clustered with each image.
      active_search_camera_set_max_angle:
        type: number
        minimum: 0
        maximum: 180
        default: 60.0
        description: Maximal difference of viewing directions inside a camera set, degrees.
      ratio_test:
        type: number
        exclusiveMinimum: 0
        maximum: 1
        default: 0.7
        description: tau, Lowe's ratio test on descriptor distances (VPS).
      ratio_test_scope:
        type: string
        enum: [global, word]
        default: global
        description: >
          Where the two neighbours of the ratio test come from (mode hybrid).
          global: the two nearest full points of the whole map (exact integer
          scan of the full points; the word of a feature only orders the
          search: ascending full points in its word, empty words last), so a
          second neighbour exists at any density of full points, including
          compressed maps whose words hold zero or one full point; word: the
          two nearest in the feature's word (VPS of Sattler et al.; needs
          words holding two full points, see accept_single_candidate). Active
          Search always uses word. Measured (tests/benchmarks/bench_matching.py,
          hybrid maps of the four shared scenes at 1-5%): word registers 8 of
          106, global 82. The global scan costs a few ms per query at a few
          hundred full points; on a dense map (method none, DTU: 16K full
          points) word is as good (16/16) and cheaper (matching ~1.5 ms
          instead of ~60 ms).
      ratio_test_cell_points:
        type: integer
        minimum: 0
        default: 250
        description: >
          ratio_test_scope global on large maps: the two nearest full points
          are searched among those whose word lies under the query word's
          node on a coarse vocabulary-tree level, the deepest level whose
          nodes hold on average at least this many full points; the whole
          map when no level does (fewer than 2,500 full points with a
          10-branch tree, 4,000 with a 16-branch one), so smaller maps keep the exact global
          test. 0: always the whole map. Keeps the matching cost per query
          feature near this number instead of growing with the map. Matching
          median per query: 1.92 -> 0.66 ms on the 1.9M-point synthetic map
          at 1.5% (6,307 full points, 10 cells; 98 instead of 99 of 100
          queries registered), 35.4 -> 4.7 ms on DTU scan37's uncompressed
          map (same registrations): tests/benchmarks/bench_localization_scale.py.
      search_empty_words:
        type: boolean
        default: true
        description: >
          ratio_test_scope global: also search the query features whose word
          holds no full point (after the others, while fewer than
          max_num_matches points are matched); false: only features of words
          holding full points (VPS's candidates). At small budgets those
          features are about half of a query's and the N_t stop is not
          reached, so false halves matching (DTU scan37 at 1.5%, 16 queries:
          3.9 instead of 7.3 ms, a query 10.5 instead of 14.1 ms, 16 of 16
          registered either way; bench_matching.py --variants default
          no_empty) but needs larger maps: hybrid B90
          0.2 / 0.25 / 0.25 / 1% of the point bytes instead of 0.15 / 0.2 /
          0.15 / 0.6% on fountain / entry / DTU / templeRing, and 13 of its
          1,420 poses off by more than 0.5 m or 5 degrees instead of 6 of
          1,564 (bench_operating_point.py, fine grid, three splits pooled,
          --set localization.search_empty_words=false; 2026-12-18).
      max_num_matches:
        type: integer
        default: 100
        description: >
          N_t, VPS stops after this many matched full points (features are
          searched in ascending order of search cost); 0 or negative: no limit.
          The stop alone holds back maps of many full points: on the 1M-point
          synthetic map (100 queries) kcover at 1.5 / 3 / 5% of the map bytes
          (6K-33K full points) registers 94 / 77 / 55 queries with it, and 99
          each with 0, at 3-9x the time a query. retry_without_limit (below)
          gets the 99 at the stop's time for the queries that register at N_t.
      retry_without_limit:
        type: boolean
        default: true
        description: >
          When N_t (max_num_matches) stopped the matching and the pose from
          those matches is not accepted, match again with every feature
          searched and estimate once more (both modes). Queries that register
          at N_t, and queries with fewer than N_t matches, are unaffected; a
          query that fails at N_t pays a whole matching pass. 1M-point
          synthetic map, 100 queries (bench_localization_scale.py --b90 --
          --sizes 1000000 --methods hybrid,kcover,kcd,random, with and without
          --retry_without_limit=false; 2026-12-18), registered without / with:
          kcover 94 / 99, 77 / 99, 55 / 99 at 1.5 / 3 / 5% of the map bytes,
          kcd 94 / 99, 72 / 99, 50 / 99, random 0 / 33, 0 / 90, 2 / 98 (its
          B90 from none to 3%), hybrid 98 / 99 at 3% and the same 99 at
          0.25-5% (all correct). Median CPU time a query (a separate pair of
          runs, one after the other): hybrid 4.46 / 4.39 ms at 1.5% and
          8.34 / 8.70 at 5%, kcover 2.88 / 2.74 at 1.5%; the mean rises by
          the second passes: hybrid at 1.5% 5.69 / 6.92 ms (the one query no
          map registers), kcover at 5% 3.41 / 21.04 ms. On random maps, where
          most queries fail at N_t, the median rises from 3-6 to 15-90 ms.
          false: the paper's VPS, which stops at N_t.
      accept_single_candidate:
        type: boolean
        default: false
        description: >
          ratio_test_scope word only: accept, untested, the match of a feature whose word holds a single
          full point (no second neighbour for the ratio test). The paper needs
          two points per word; accepting lets the cheapest (single-point)
          words fill N_t with untested matches.
      max_multi_matches_per_feature:
        type: integer
        minimum: 0
        default: 0
        description: >
          A feature whose word holds more compressed points than this gets no
          multi-matches (too ambiguous to verify); 0: no cap.
      multi_matches:
        type: boolean
        default: true
        description: >
          Score pose hypotheses on unique and multi-matches (hybrid); false:
          unique matches only (the "without modified RANSAC" ablation).
      inlier_threshold:
        type: number
        exclusiveMinimum: 0
        default: 3.1622776601683795
        description: RANSAC reprojection error threshold in pixels (sqrt(10), Sattler et al.).
      confidence:
        type: number
        exclusiveMinimum: 0
        exclusiveMaximum: 1
        default: 0.95
        description: Confidence of the adaptive iteration bound (the log(0.05) of Sattler et al.).
      min_inlier_ratio:
        type: number
        minimum: 0
        maximum: 1
        default: 0.0
        description: >
          R, the iteration bound assumes an inlier ratio of at least
          max(best hypothesis' inlier ratio, R, min_num_inliers / |M|). Sattler
          et al. use R = 0.2 so hopeless queries stop fast, but that bound (373
          P3P trials) gives up on queries with 10-15% inliers; at 0 the bound
          follows the best hypothesis found, capped by max_ransac_iterations
          (ransac.h).
      min_ransac_iterations:
        type: integer
        minimum: 0
        default: 0
        description: Lower bound on RANSAC iterations.
      max_ransac_iterations:
        type: integer
        minimum: 1
        default: 10000
        description: T, hard cap on RANSAC iterations (dropped samples count).
      covisibility_sampling:
        type: boolean
        default: true
        description: >
          Co-visibility guided sampling: further sample matches are drawn
          among those sharing an observing database image with the first,
          and RANSAC's stopping rule counts the trials this sampling needs;
          false: uniform sampling.
      sampling_weights:
        type: string
        enum: [ratio, uniform]
        default: ratio
        description: >
          Draws of co-visibility sampling. ratio: each match in proportion
          to max(sampling_weight_floor, (1 - r / ratio_test)^2), r its Lowe
          ratio d1 / d2 (a small ratio is likelier a correct match), the
          stopping rule following the same draws, so it keeps its
          confidence; uniform: the paper's uniform draws. Median RANSAC
          trials on the 1.9M-point synthetic map at 1.5% (12% correct unique
          matches): 374 uniform, 28 ratio, same registrations
          (tests/benchmarks/bench_localization_scale.py).
      sampling_weight_floor:
        type: number
        exclusiveMinimum: 0
        maximum: 1
        default: 0.02
        description: >
          Least sampling weight of a match (sampling_weights ratio), relative
          to a match of ratio 0: matches that pass the ratio test narrowly
          are still drawn.
      min_num_inliers:
        type: integer
        minimum: 0
        default: 12
        description: Inlier query features needed to register a query.
      min_inlier_spread:
        type: number
        minimum: 0
        exclusiveMaximum: 1
        default: 0.02
        description: >
          Pose acceptance: the inlier keypoints' standard deviation along their
          narrowest direction must be at least this fraction of the image's
          shorter side (a pose supported by one small patch is ill-conditioned
          or a chance agreement of wrong matches). The other checks: at least
          min_num_inliers inliers, all in front of the camera, and for unknown
          focal a focal within [p4pf_min_focal, p4pf_max_focal] of the prior
          (CheckPoseAcceptance in estimators/absolute_pose.h).
      max_rotation_uncertainty_deg:
        type: number
        minimum: 0
        default: 1.5
        description: >
          Pose acceptance: with the inlier whose removal matters most left
          out, the rotation's standard deviation about its least determined
          axis (Gauss-Newton covariance of the inliers) at the reprojection
          noise the inliers show, but at least 0.5 px, must be at most this
          many degrees; 0 disables the check. Near the 12-inlier threshold
          the inliers can lie on one small, nearly planar patch that leaves
          the rotation free but for one wrong match, which then pins a wrong
          pose; such poses fit their inliers loosely. On the shared scenes'
          maps of all four methods (both grids of bench_operating_point.py)
          it refuses 7 of the 14 poses more than 0.5 m / 5 degrees off and 22
          of about 7,400 correct ones (LeaveOneOutRotationStdDeg and
          InlierReprojectionNoisePx in estimators/absolute_pose.h).
      refine:
        type: boolean
        default: true
        description: Levenberg-Marquardt refinement of the best pose on its inliers, then recount.
      refine_loss:
        type: string
        enum: [cauchy, huber, trivial]
        default: cauchy
        description: Robust loss of the refinement.
      refine_loss_scale:
        type: number
        exclusiveMinimum: 0
        default: 1.0
        description: Scale of the robust loss, pixels.
      refine_max_iterations:
        type: integer
        minimum: 1
        default: 100
        description: Levenberg-Marquardt iterations per refinement.
      refine_rounds:
        type: integer
        minimum: 1
        default: 2
        description: Refine / recount rounds, repeated while the inliers grow.
      p4pf_solver:
        type: string
        enum: [minimal, macaulay, search]
        default: minimal
        description: >
          Unknown focal: the P4Pf solver (solvers/p4pf.h). minimal: the minimal
          solver (three quadrics in the camera matrix's null-space chart, a
          degree-8 resultant, Sturm roots; up to 8 solutions, ~2-4 us, any focal
          within p4pf_min_focal .. p4pf_max_focal; P4PfMinimal); macaulay: the
          least-squares closed form (depths from a degree-4 Macaulay matrix, one
          solution, ~18 us, noise-sensitive; P4PfClosedForm); search: the focal
          search over p4pf_focal_samples P3P seeds plus Levenberg-Marquardt
          (~60 us, misses focals far from the prior; P4Pf).
      p4pf_min_focal:
        type: number
        exclusiveMinimum: 0
        default: 0.05
        description: >
          Lower end of the focal range, in units of the guessed focal: the
          closed-form solver's solutions and accepted poses (also for Active
          Search's DLT) outside it are dropped; the search range of the
          focal-search solver.
      p4pf_max_focal:
        type: number
        exclusiveMinimum: 0
        default: 20.0
        description: Upper end of the focal range, in units of the guessed focal.
      p4pf_focal_samples:
        type: integer
        minimum: 2
        default: 32
        description: Focal samples seeding the focal-search solver (p4pf_solver search).
      seed:
        type: integer
        minimum: 0
        default: 0
        description: Base seed of the per-query RANSAC seeds (results do not depend on threads).
  evaluation:
    type: object
    additionalProperties: false
    default: {}
    properties:
      thresholds:
        type: array
        description: >
          Recall thresholds as [position, rotation in degrees] pairs (position
          in map units: metres for metric maps). The defaults are the
          visuallocalization.net ones; object-scale scenes want smaller ones.
        items:
          type: array
          items: {type: number, exclusiveMinimum: 0}
          minItems: 2
          maxItems: 2
        default: [[0.25, 2], [0.5, 5], [5, 10]]
  sweep:
    type: object
    additionalProperties: false
    default: {}
    description: >
      Compression sweeps, reference rows, ablation and plots (workflow/rules/sweep.smk).
      Runs when `methods` is not empty, for every scene with queries and
      ground truth: each method at each budget gets its own map, localization
      and evaluation under results/{scene}/sweep/{method}/{budget}/, and
      results/sweep/ gets the table (CSV + Markdown) and the plots.
    properties:
      methods:
        type: array
        items: {type: string, enum: [hybrid, kcover, kcd, random]}
        uniqueItems: true
        default: []
        description: Compression methods swept; empty (default) runs no sweep.
      budgets:
        type: array
        items: {type: number, exclusiveMinimum: 0, exclusiveMaximum: 1}
        uniqueItems: true
        default: [0.005, 0.0075, 0.01, 0.015, 0.02, 0.03, 0.05, 0.075, 0.1]
        description: >
          Budgets as compression.budget: a fraction of the uncompressed map's
          bytes including its fixed part (image table, metadata), exactly as
          `compress` counts them, so equal budgets are equal bytes. A budget
          below a map's fixed bytes is refused by `compress` and shows as
          `failed` in the table (see budget_basis).
      budget_basis:
        type: string
        enum: [map, points]
        default: map
        description: >
          map: a budget is a fraction of the whole uncompressed map, fixed bytes
          included (compression.budget, as `compress` counts it). points: a
          fraction of the uncompressed map's point bytes (the paper's "1.5% of
          the points"); the map then holds the fixed bytes plus that share,
          passed to `compress` as (fixed + b (U - fixed)) / U using the
          method-none map's fixed and uncompressed bytes. Maps of all methods
          at one budget still have equal bytes.
      references:
        type: boolean
        default: true
        description: >
          Also run the reference rows on the uncompressed (method none) map:
          results/{scene}/reference/active_search/ (native localizer in
          `reference_mode`) and results/{scene}/reference/exhaustive/
          (workflow/scripts/localize_exhaustive.py).
      reference_mode:
        type: [string, "null"]
        default: null
        description: >
          localization.mode of the uncompressed reference row; null: active_search
          (hybrid: VPS on the uncompressed map).
      ablation_budget:
        type: [number, "null"]
        exclusiveMinimum: 0
        exclusiveMaximum: 1
        default: 0.015
        description: >
          Budget of the hybrid ablation (grid cells on / off x multi-match RANSAC
          on / off, Table 1 of Camposeco et al.) under results/{scene}/ablation/;
          null: no ablation. "Grid on" is compression.cells_per_image, which
          compression.min_cell_points reduces at small budgets: where it
          reaches one cell (templeRing at 1.5%), both variants select the same
          points; the compress log says the cells used ("cells per image: N").
      picture_budget:
        type: [number, "null"]
        exclusiveMinimum: 0
        exclusiveMaximum: 1
        default: 0.015
        description: >
          Budget of the hybrid map drawn top-down (all scene points, full points
          red, compressed points green, cameras); null: no picture.
      exhaustive:
        type: object
        additionalProperties: false
        default: {}
        description: Options of the exhaustive baseline (localize_exhaustive.py ExhaustiveOptions).
        properties:
          ratio:
            type: number
            exclusiveMinimum: 0
            maximum: 1
            default: 0.8
            description: Lowe's ratio test (hloc's value for SIFT).
          max_error_px:
            type: number
            exclusiveMinimum: 0
            default: 12.0
            description: RANSAC reprojection threshold, pixels (COLMAP's default).
          min_inliers:
            type: integer
            minimum: 0
            default: 12
            description: Inliers needed to register a query.
          seed:
            type: integer
            minimum: 0
            default: 0
            description: RANSAC seed.
