<?xml version="1.0"?>
<!-- An empty CF area type table for the CF checker: grainlab's files give no area_type (tests/cf.py). -->
<area_type_table>
  <version_number>0</version_number>
  <date>none: grainlab's files give no area_type</date>
</area_type_table>
