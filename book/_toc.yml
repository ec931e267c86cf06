format: jb-book
root: intro
parts:
  - caption: The paper's results
    chapters:
      - file: pages/claims
      - file: readings
      - file: pages/architecture
      - file: pages/summary_table
      - file: pages/reward_table
      - file: pages/defense_MsPacman
      - file: pages/defense_Breakout
      - file: pages/defense_SpaceInvaders
      - file: pages/qualitative_MsPacman
      - file: pages/qualitative_Breakout
      - file: pages/qualitative_SpaceInvaders
      - file: pages/attention_MsPacman
      - file: pages/attention_Breakout
      - file: pages/attention_SpaceInvaders
  - caption: Beyond the paper
    chapters:
      - file: pages/findings
      - file: pages/beyond_budget
      - file: pages/beyond_adaptive
      - file: pages/beyond_sweep_MsPacman
      - file: pages/beyond_sweep_Breakout
      - file: pages/beyond_sweep_SpaceInvaders
      - file: pages/beyond_strength
      - file: pages/beyond_suite
      - file: pages/beyond_transfer
      - file: pages/beyond_ablation
      - file: pages/beyond_play
      - file: pages/beyond_bam_form
      - file: pages/beyond_inference
  - caption: How we got there
    chapters:
      - file: running
      - file: pages/training_curves
      - file: pages/status
      - file: pages/performance
