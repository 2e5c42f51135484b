"""Behaviour-policy training: the online SAC runs whose actors become the shipped policies that
the locomotion tasks' medium data comes from (`activerl behavior train` / `export`).

It sits above the learners it trains (SAC) and the tasks whose environments it acts in.
"""
