# QFTbx's own designs (the controller in each examples/*.qft file, <results><loop-shaping><controller>),
# one entry per spec here.  Read from Isaac-Martinez-Forte/QFTbx at the commit given per entry.
#   zpk: QFTbx's form k*prod(s + z)/prod(s + p) (k = the gain QFTbx reports; lim s^r C(s));
#   controller: the same controller as qft elements (gain = k*prod(z)/prod(p));
#   readme_gain: the figure examples/README.md (commit 0654f760) prints for it;
#   qftbx_check: QFTbx's own verdict in the file (worst excess over the specs at the design
#   frequencies in dB, negative = met; plants of its sweep; certified least gain where given).
qftbx: {repository: Isaac-Martinez-Forte/QFTbx, readme_commit: 0654f760c715d77b67b82e66bd9398c13eae5a5f}
problems:
  toolbox-1:
    source: examples/toolbox-1.qft
    commit: 0654f760c715d77b67b82e66bd9398c13eae5a5f
    zpk:
      k: 50.22042228680487
      zeros: [1000]
      poles: [132.82102330225868]
    controller:
    - {gain: 378.1059732729137}
    - {real_zero: 1000}
    - {real_pole: 132.82102330225868}
    qftbx_gain: 50.22042228680487
    readme_gain: '50.2204'
    readme_line: examples/README.md, table 'The problems' / 'The extended versions', row `toolbox-1`
    qftbx_check: {worst_excess_db: -1.000088900582341e-12, family_members: 729, certified_lower_bound: 48.37425133323697}
  toolbox-2:
    source: examples/toolbox-2.qft
    commit: 0654f760c715d77b67b82e66bd9398c13eae5a5f
    zpk:
      k: 568.3937738254742
      zeros: [1.96310546875]
      poles: [140.59435548758844]
    controller:
    - {gain: 7.936427617812455}
    - {real_zero: 1.96310546875}
    - {real_pole: 140.59435548758844}
    qftbx_gain: 568.3937738254742
    readme_gain: '568.394'
    readme_line: examples/README.md, table 'The problems' / 'The extended versions', row `toolbox-2`
    qftbx_check: {worst_excess_db: -1.000088900582341e-12, family_members: 625, certified_lower_bound: 562.7029596640322}
  acc90:
    source: examples/acc90.qft
    commit: 24d182ba020925ae53d8595f79d603b209c4d6ab
    zpk:
      k: 10000000.0
      zeros: [0.142766, 0.13233, 0.60453125]
      poles: [50.66, 7.202, 318.8, 39.79]
    controller:
    - {gain: 0.02467694002371144}
    - {real_zero: 0.142766}
    - {real_zero: 0.13233}
    - {real_zero: 0.60453125}
    - {real_pole: 50.66}
    - {real_pole: 7.202}
    - {real_pole: 318.8}
    - {real_pole: 39.79}
    qftbx_gain: 10000000.0
    readme_gain: 10^7
    readme_line: examples/README.md, table 'The problems' / 'The extended versions', row `acc90`
    qftbx_check: {worst_excess_db: -0.7571985554612644, family_members: 625, certified_lower_bound: null}
  acc90-toolbox:
    source: examples/acc90-toolbox.qft
    commit: 0654f760c715d77b67b82e66bd9398c13eae5a5f
    zpk:
      k: 0.017525998881359618
      zeros: [0.01]
      poles: [0.30900748033286063, 0.0862176513671875]
    controller:
    - {gain: 0.006578359426910915}
    - {real_zero: 0.01}
    - {real_pole: 0.30900748033286063}
    - {real_pole: 0.0862176513671875}
    qftbx_gain: 0.017525998881359618
    readme_gain: '0.017526'
    readme_line: examples/README.md, table 'The problems' / 'The extended versions', row `acc90-toolbox`
    qftbx_check: {worst_excess_db: -1.0054179711005418e-12, family_members: 602, certified_lower_bound: 0.01682784434560335}
  dcm-k:
    source: examples/dcm-k.qft
    commit: 24d182ba020925ae53d8595f79d603b209c4d6ab
    zpk:
      k: 399855.42491721915
      zeros: [1.812426772666972]
      poles: [313.3726804689935, 315.8537266418101]
    controller:
    - {gain: 7.321774070517749}
    - {real_zero: 1.812426772666972}
    - {real_pole: 313.3726804689935}
    - {real_pole: 315.8537266418101}
    qftbx_gain: 399855.42491721915
    readme_gain: '399855'
    readme_line: examples/README.md, table 'The problems' / 'The extended versions', row `dcm-k`
    qftbx_check: {worst_excess_db: -1.0000229810902539e-12, family_members: 625, certified_lower_bound: 393064.4540519567}
  dcm-ka-w5:
    source: examples/dcm-ka-w5.qft
    commit: 24d182ba020925ae53d8595f79d603b209c4d6ab
    zpk:
      k: 568.3937738254742
      zeros: [1.96310546875]
      poles: [140.59435548758844]
    controller:
    - {gain: 7.936427617812455}
    - {real_zero: 1.96310546875}
    - {real_pole: 140.59435548758844}
    qftbx_gain: 568.3937738254742
    readme_gain: '568.394'
    readme_line: examples/README.md, table 'The problems' / 'The extended versions', row `dcm-ka-w5`
    qftbx_check: {worst_excess_db: -1.000088900582341e-12, family_members: 625, certified_lower_bound: 562.7029596640322}
  dcm-ka-w8:
    source: examples/dcm-ka-w8.qft
    commit: 0654f760c715d77b67b82e66bd9398c13eae5a5f
    zpk:
      k: 0.3260471738365522
      zeros: [1.5053463745117186, 1000]
      poles: [75.38894608789083]
    controller:
    - {gain: 6.510423033138564}
    - {real_zero: 1.5053463745117186}
    - {real_zero: 1000}
    - {real_pole: 75.38894608789083}
    qftbx_gain: 0.3260471738365522
    readme_gain: '0.326047'
    readme_line: examples/README.md, table 'The problems' / 'The extended versions', row `dcm-ka-w8`
    qftbx_check: {worst_excess_db: -1.0018652574217413e-12, family_members: 625, certified_lower_bound: 0.323282031122391}
  dcm-AC:
    source: examples/dcm-AC.qft
    commit: 24d182ba020925ae53d8595f79d603b209c4d6ab
    zpk:
      k: 0.3002278719985906
      zeros: [1000, 1.6671785445795637]
      poles: [75.33820188624924]
    controller:
    - {gain: 6.643820188814294}
    - {real_zero: 1000}
    - {real_zero: 1.6671785445795637}
    - {real_pole: 75.33820188624924}
    qftbx_gain: 0.3002278719985906
    readme_gain: '0.300228'
    readme_line: examples/README.md, table 'The problems' / 'The extended versions', row `dcm-AC`
    qftbx_check: {worst_excess_db: -1.0054179711005418e-12, family_members: 625, certified_lower_bound: 0.2972553800438475}
  dcm-T33:
    source: examples/dcm-T33.qft
    commit: 145cf7d4e37aa436454214dc4e87802fc8727006
    zpk:
      k: 68.52403457173699
      zeros: [1.3427277036703278]
      poles: [68.11145654173725]
    controller:
    - {gain: 1.3508611364132745}
    - {real_zero: 1.3427277036703278}
    - {real_pole: 68.11145654173725}
    qftbx_gain: 68.52403457173699
    readme_gain: '68.524'
    readme_line: examples/README.md, table 'The problems' / 'The extended versions', row `dcm-T33`
    qftbx_check: {worst_excess_db: -1.0018652574217413e-12, family_members: 625, certified_lower_bound: null}
  dcm-hs72:
    source: examples/dcm-hs72.qft
    commit: 24d182ba020925ae53d8595f79d603b209c4d6ab
    zpk:
      k: 26416.08950113271
      zeros: [1.7122910482644718]
      poles: [186.53157226562502, 191.4143359375]
    controller:
    - {gain: 1.2668328068051296}
    - {real_zero: 1.7122910482644718}
    - {real_pole: 186.53157226562502}
    - {real_pole: 191.4143359375}
    qftbx_gain: 26416.08950113271
    readme_gain: '26416.1'
    readme_line: examples/README.md, table 'The problems' / 'The extended versions', row `dcm-hs72`
    qftbx_check: {worst_excess_db: -1.0089706847793423e-12, family_members: 625, certified_lower_bound: 26089.27115024293}
  msf:
    source: examples/msf.qft
    commit: 0654f760c715d77b67b82e66bd9398c13eae5a5f
    zpk:
      k: 233.73838036859942
      zeros: [4.582616680743808]
      poles: [0.01, 64.45820588944741]
    controller:
    - {gain: 1661.7487037170888}
    - {real_zero: 4.582616680743808}
    - {real_pole: 0.01}
    - {real_pole: 64.45820588944741}
    qftbx_gain: 233.73838036859942
    readme_gain: '233.738'
    readme_line: examples/README.md, table 'The problems' / 'The extended versions', row `msf`
    qftbx_check: {worst_excess_db: -1.0001164393175221e-12, family_members: 625, certified_lower_bound: 228.12215480091726}
  maglev-lower:
    source: examples/maglev-lower.qft
    commit: 24d182ba020925ae53d8595f79d603b209c4d6ab
    zpk:
      k: 0.01
      zeros: [7.822421875, 1000]
      poles: [0.01]
    controller:
    - {gain: 7822.421875}
    - {real_zero: 7.822421875}
    - {real_zero: 1000}
    - {real_pole: 0.01}
    qftbx_gain: 0.01
    readme_gain: '0.01'
    readme_line: examples/README.md, table 'The problems' / 'The extended versions', row `maglev-lower`
    qftbx_check: {worst_excess_db: -0.0012785251864916342, family_members: 625, certified_lower_bound: null}
  maglev-upper:
    source: examples/maglev-upper.qft
    commit: 24d182ba020925ae53d8595f79d603b209c4d6ab
    zpk:
      k: 708.5027243357351
      zeros: [726.565075507182]
      poles: [726.5654076529383]
    controller:
    - {gain: 708.5024004472444}
    - {real_zero: 726.565075507182}
    - {real_pole: 726.5654076529383}
    qftbx_gain: 708.5027243357351
    readme_gain: '708.503'
    readme_line: examples/README.md, table 'The problems' / 'The extended versions', row `maglev-upper`
    qftbx_check: {worst_excess_db: -1.000544265494785e-12, family_members: 625, certified_lower_bound: 678.6640949213281}
  fopdt:
    source: examples/fopdt.qft
    commit: 24d182ba020925ae53d8595f79d603b209c4d6ab
    zpk:
      k: 0.06393924765496914
      zeros: [2.085174560546875, 31.624351671617823]
      poles: [0.01]
    controller:
    - {gain: 421.6300641391633}
    - {real_zero: 2.085174560546875}
    - {real_zero: 31.624351671617823}
    - {real_pole: 0.01}
    qftbx_gain: 0.06393924765496914
    readme_gain: '0.0639392'
    readme_line: examples/README.md, table 'The problems' / 'The extended versions', row `fopdt`
    qftbx_check: {worst_excess_db: -1.0011505513496388e-12, family_members: 729, certified_lower_bound: 0.06005762295297551}
  unstable:
    source: examples/unstable.qft
    commit: 24d182ba020925ae53d8595f79d603b209c4d6ab
    zpk:
      k: 5.204710654828128
      zeros: []
      poles: []
    controller:
    - {gain: 5.204710654828128}
    qftbx_gain: 5.204710654828128
    readme_gain: '5.20471'
    readme_line: examples/README.md, table 'The problems' / 'The extended versions', row `unstable`
    qftbx_check: {worst_excess_db: -1.007194327939942e-12, family_members: 625, certified_lower_bound: 5.035557544288215}
  toolbox-2-extended:
    source: examples/toolbox-2-extended.qft
    commit: 24d182ba020925ae53d8595f79d603b209c4d6ab
    zpk:
      k: 1297.911406641475
      zeros: [3.763431300585179]
      poles: [329.8719570829659]
    controller:
    - {gain: 14.80756489983337}
    - {real_zero: 3.763431300585179}
    - {real_pole: 329.8719570829659}
    qftbx_gain: 1297.911406641475
    readme_gain: '1297.91'
    readme_line: examples/README.md, table 'The problems' / 'The extended versions', row `toolbox-2`
    qftbx_check: {worst_excess_db: -1.0054179711005418e-12, family_members: 625, certified_lower_bound: 1261.9641939890912}
  acc90-extended:
    source: examples/acc90-extended.qft
    commit: 24d182ba020925ae53d8595f79d603b209c4d6ab
    zpk:
      k: 10000000.0
      zeros: [0.142766, 0.24059999999999998, 0.8221625]
      poles: [50.66, 72.02, 31.880000000000003, 39.79]
    controller:
    - {gain: 0.061019342604086486}
    - {real_zero: 0.142766}
    - {real_zero: 0.24059999999999998}
    - {real_zero: 0.8221625}
    - {real_pole: 50.66}
    - {real_pole: 72.02}
    - {real_pole: 31.880000000000003}
    - {real_pole: 39.79}
    qftbx_gain: 10000000.0
    readme_gain: 10^7
    readme_line: examples/README.md, table 'The problems' / 'The extended versions', row `acc90`
    qftbx_check: {worst_excess_db: -1.2810944303734488, family_members: 602, certified_lower_bound: null}
  acc90-toolbox-extended:
    source: examples/acc90-toolbox-extended.qft
    commit: 24d182ba020925ae53d8595f79d603b209c4d6ab
    zpk:
      k: 0.06759083891844703
      zeros: [0.064876708984375]
      poles: [0.42462402343750005, 0.43681884765625]
    controller:
    - {gain: 0.02364126538062194}
    - {real_zero: 0.064876708984375}
    - {real_pole: 0.42462402343750005}
    - {real_pole: 0.43681884765625}
    qftbx_gain: 0.06759083891844703
    readme_gain: '0.0675908'
    readme_line: examples/README.md, table 'The problems' / 'The extended versions', row `acc90-toolbox`
    qftbx_check: {worst_excess_db: -1.0107470416187425e-12, family_members: 602, certified_lower_bound: 0.06555586522013239}
  dcm-k-extended:
    source: examples/dcm-k-extended.qft
    commit: 0654f760c715d77b67b82e66bd9398c13eae5a5f
    zpk:
      k: 3218039.9732185774
      zeros: [3.787915948695553]
      poles: [905.4663607811918, 904.292476975416]
    controller:
    - {gain: 14.887114545048583}
    - {real_zero: 3.787915948695553}
    - {real_pole: 905.4663607811918}
    - {real_pole: 904.292476975416}
    qftbx_gain: 3218039.9732185774
    readme_gain: 3.21804e6
    readme_line: examples/README.md, table 'The problems' / 'The extended versions', row `dcm-k`
    qftbx_check: {worst_excess_db: -1.0018652574217413e-12, family_members: 625, certified_lower_bound: 2959529.838625401}
  dcm-ka-w5-extended:
    source: examples/dcm-ka-w5-extended.qft
    commit: 24d182ba020925ae53d8595f79d603b209c4d6ab
    zpk:
      k: 1298.9279787218204
      zeros: [3.7331072998046873]
      poles: [329.9725982372139]
    controller:
    - {gain: 14.695273320244162}
    - {real_zero: 3.7331072998046873}
    - {real_pole: 329.9725982372139}
    qftbx_gain: 1298.9279787218204
    readme_gain: '1298.93'
    readme_line: examples/README.md, table 'The problems' / 'The extended versions', row `dcm-ka-w5`
    qftbx_check: {worst_excess_db: -1.000088900582341e-12, family_members: 625, certified_lower_bound: 1257.6713166981533}
  dcm-ka-w8-extended:
    source: examples/dcm-ka-w8-extended.qft
    commit: 24d182ba020925ae53d8595f79d603b209c4d6ab
    zpk:
      k: 0.6803626755671608
      zeros: [1000, 1.6842068179562555]
      poles: [172.44907228462108]
    controller:
    - {gain: 6.644694817389054}
    - {real_zero: 1000}
    - {real_zero: 1.6842068179562555}
    - {real_pole: 172.44907228462108}
    qftbx_gain: 0.6803626755671608
    readme_gain: '0.680363'
    readme_line: examples/README.md, table 'The problems' / 'The extended versions', row `dcm-ka-w8`
    qftbx_check: {worst_excess_db: -1.0018652574217413e-12, family_members: 625, certified_lower_bound: 0.6578784739318981}
  dcm-AC-extended:
    source: examples/dcm-AC-extended.qft
    commit: 0654f760c715d77b67b82e66bd9398c13eae5a5f
    zpk:
      k: 0.5961365373341837
      zeros: [1000, 1.96310546875]
      poles: [164.29729921160282]
    controller:
    - {gain: 7.122934474140025}
    - {real_zero: 1000}
    - {real_zero: 1.96310546875}
    - {real_pole: 164.29729921160282}
    qftbx_gain: 0.5961365373341837
    readme_gain: '0.596137'
    readme_line: examples/README.md, table 'The problems' / 'The extended versions', row `dcm-AC`
    qftbx_check: {worst_excess_db: -1.0018652574217413e-12, family_members: 625, certified_lower_bound: 0.5834237424019514}
  msf-extended:
    source: examples/msf-extended.qft
    commit: 0654f760c715d77b67b82e66bd9398c13eae5a5f
    zpk:
      k: 1484.589364442884
      zeros: [2.9065205446717526]
      poles: [0.010070109934268216, 258.2354370026568]
    controller:
    - {gain: 1659.3182552312564}
    - {real_zero: 2.9065205446717526}
    - {real_pole: 0.010070109934268216}
    - {real_pole: 258.2354370026568}
    qftbx_gain: 1484.589364442884
    readme_gain: '1484.59'
    readme_line: examples/README.md, table 'The problems' / 'The extended versions', row `msf`
    qftbx_check: {worst_excess_db: -1.0016874211603993e-12, family_members: 625, certified_lower_bound: 1430.8250791601442}
  maglev-lower-extended:
    source: examples/maglev-lower-extended.qft
    commit: 24d182ba020925ae53d8595f79d603b209c4d6ab
    zpk:
      k: 0.08219217302184552
      zeros: [12.216909179687498, 12.708680090055136]
      poles: [0.01]
    controller:
    - {gain: 1276.122175249597}
    - {real_zero: 12.216909179687498}
    - {real_zero: 12.708680090055136}
    - {real_pole: 0.01}
    qftbx_gain: 0.08219217302184552
    readme_gain: '0.0821922'
    readme_line: examples/README.md, table 'The problems' / 'The extended versions', row `maglev-lower`
    qftbx_check: {worst_excess_db: -1.0000737217519262e-12, family_members: 625, certified_lower_bound: 0.08111886296845097}
  maglev-upper-extended:
    source: examples/maglev-upper-extended.qft
    commit: 24d182ba020925ae53d8595f79d603b209c4d6ab
    zpk:
      k: 38.48271566815796
      zeros: [19.663123779296875, 3.18379638671875]
      poles: [257.819921875, 0.01]
    controller:
    - {gain: 934.4305702941264}
    - {real_zero: 19.663123779296875}
    - {real_zero: 3.18379638671875}
    - {real_pole: 257.819921875}
    - {real_pole: 0.01}
    qftbx_gain: 38.48271566815796
    readme_gain: '38.4827'
    readme_line: examples/README.md, table 'The problems' / 'The extended versions', row `maglev-upper`
    qftbx_check: {worst_excess_db: -1.000088900582341e-12, family_members: 625, certified_lower_bound: 36.81338784233671}
  fopdt-extended:
    source: examples/fopdt-extended.qft
    commit: 24d182ba020925ae53d8595f79d603b209c4d6ab
    zpk:
      k: 0.06470003492795073
      zeros: [31.259687500000002, 2.085174560546875]
      poles: [0.01]
    controller:
    - {gain: 421.72715395936126}
    - {real_zero: 31.259687500000002}
    - {real_zero: 2.085174560546875}
    - {real_pole: 0.01}
    qftbx_gain: 0.06470003492795073
    readme_gain: '0.0647'
    readme_line: examples/README.md, table 'The problems' / 'The extended versions', row `fopdt`
    qftbx_check: {worst_excess_db: -1.0011019790923115e-12, family_members: 729, certified_lower_bound: 0.06005762295297551}
  unstable-extended:
    source: examples/unstable-extended.qft
    commit: 24d182ba020925ae53d8595f79d603b209c4d6ab
    zpk:
      k: 5.234012898716614
      zeros: []
      poles: []
    controller:
    - {gain: 5.234012898716614}
    qftbx_gain: 5.234012898716614
    readme_gain: '5.23401'
    readme_line: examples/README.md, table 'The problems' / 'The extended versions', row `unstable`
    qftbx_check: {worst_excess_db: -1.0009770790020411e-12, family_members: 625, certified_lower_bound: 5.063042095439665}
