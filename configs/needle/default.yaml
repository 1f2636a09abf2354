# Needle determination from a mask (advseg.needle.NeedleConfig).
slope_tol_deg: 10.0      # a part joins the main part when its direction is within this of the axis
min_area_px: 8           # smaller connected parts are noise
tip_rule: far_from_entry # far_from_entry | deepest | entry_left | entry_right
border_px: 3.0
