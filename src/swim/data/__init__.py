"""On-disk formats shared by the stages: robot episodes, affordance clips, atomic writes."""
