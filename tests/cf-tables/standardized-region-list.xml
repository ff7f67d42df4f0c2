<?xml version="1.0"?>
<!-- An empty CF region list for the CF checker: grainlab's files name no region (tests/cf.py). -->
<standardized_region_list>
  <version_number>0</version_number>
  <date>none: grainlab's files name no region</date>
</standardized_region_list>
