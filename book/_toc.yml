format: jb-book
root: intro
parts:
  - caption: The paper's results
    chapters:
      - file: pages/claims
      - file: pages/summary_table
      - file: pages/reward_table
      - file: pages/defense_MsPacman
      - file: pages/defense_Breakout
      - file: pages/defense_SpaceInvaders
      - file: pages/qualitative
      - file: pages/attention
      - file: pages/architecture
  - caption: How we got there
    chapters:
      - file: readings
      - file: pages/training_curves
      - file: pages/status
