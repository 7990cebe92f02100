format: jb-book
root: book/intro
parts:
  - caption: Getting started
    chapters:
      - file: book/syllabus
      - file: book/notation
      - file: book/glossary
  - caption: Sensors and the field
    chapters:
      - file: book/sensors
      - file: book/field_heading
  - caption: Calibration by neural network
    chapters:
      - file: book/ann
        sections:
          - file: book/ann_heading
          - file: book/ann_table_5_1
          - file: book/ann_distortion
  - caption: Estimation
    chapters:
      - file: book/least_squares
        sections:
          - file: book/least_squares_bias
          - file: book/least_squares_attitude_free
          - file: book/least_squares_full_calibration
      - file: book/kalman
      - file: book/ekf
        sections:
          - file: book/ekf_model
          - file: book/ekf_thesis_filters
          - file: book/ekf_least_squares
          - file: book/ekf_bias_filter
  - caption: What calibration is for
    chapters:
      - file: book/attitude_determination
  - caption: Calibration in flight, without attitude
    chapters:
      - file: book/ukf
  - caption: The comparison
    chapters:
      - file: book/comparison
  - caption: Back matter
    chapters:
      - file: book/equations
      - file: book/api
      - file: book/bibliography
