# @package _global_
# agent=mlcadrl_warm's budgets are agent=mlcadrl's.
defaults:
  - mlcadrl_paper
