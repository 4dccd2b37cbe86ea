website:
  sidebar:
    contents:
    - index.ipynb
    - section: The course
      contents:
      - 00_skeleton.ipynb
      - 01_music.ipynb
      - 01a_toy_music.ipynb
      - 02_data.ipynb
      - 02a_aist.ipynb
      - 02b_toy.ipynb
      - 02c_bvh.ipynb
      - 02d_dance.ipynb
      - 02e_windows.ipynb
      - 03_diffusion.ipynb
      - 03a_config.ipynb
      - 04_gtm.ipynb
      - 05_model.ipynb
      - 06_losses.ipynb
      - 07_mi.ipynb
      - 08_train.ipynb
      - 09_sampling.ipynb
      - 10_metrics.ipynb
      - 10a_evaluate.ipynb
      - 10b_editing.ipynb
      - 11_visualize.ipynb
      - 11b_video.ipynb
      - 13_reproduce.ipynb
      - 13a_what_we_tried.ipynb
    - section: 'Beside the course: the engineering'
      contents:
      - 00_files.ipynb
      - 00a_hpss.ipynb
      - 07a_checkpoints.ipynb
      - 12_cli.ipynb
      - 12a_commands.ipynb
      - 20_speed_model.ipynb
      - 21_speed_sampling.ipynb
    - section: More
      contents:
      - speed.md
